"""A crest inside a DEM cell: the skyline is the top of the bilinear surface along the column.

Two diagonal nodes of one cell stand 400 m above a flat plain, so that a column
crossing the cell near its other diagonal sees a ridge across its path whose top
lies inside the cell, between samples and away from any node or cell edge. Along a straight
path through a bilinear cell the height is quadratic in the distance, and the
renderer finds the crest from that exactly; here the test finds it by brute
force, from the same bilinear formula evaluated every 0.1 mm along the column.
As in test_cone, the DEM is in the observer's own azimuthal equidistant CRS, so
that frame and DEM coincide.
"""
import math

import numpy as np
import pytest

import perspective_relief as pr
from tests.core.test_cone import AEQD, CELL, HALF, gaussian_radius
from tests.rasters import write_geotiff

BASE, HIGH = 300.0, 700.0
FOCAL, FILM, WIDTH = 34.0, 36.0, 1201
COLUMN = 700


def ridge_in_a_cell(path, i, j):
    """The plain with nodes (i, j) and (i + 1, j + 1) raised: a ridge along that diagonal of cell (i, j)."""
    z = np.full((2 * HALF + 1, 2 * HALF + 1), BASE, np.float32)
    z[i, j] = z[i + 1, j + 1] = HIGH
    geotransform = (-(HALF + 0.5) * CELL, CELL, 0.0, (HALF + 0.5) * CELL, 0.0, -CELL)
    return write_geotiff(path, z, geotransform, AEQD), z


def bilinear(z, x, y):
    """The bilinear surface of `z` at frame points (x, y): node (i, j) stands at ((j - HALF) CELL, (HALF - i) CELL)."""
    col, row = x / CELL + HALF, HALF - y / CELL
    j, i = np.floor(col).astype(int), np.floor(row).astype(int)
    a, b = col - j, row - i
    z = z.astype(np.float64)
    top = z[i, j] + a * (z[i, j + 1] - z[i, j])
    bottom = z[i + 1, j] + a * (z[i + 1, j + 1] - z[i + 1, j])
    return top + b * (bottom - top)


# Columns through cell (i, j) a little off its low diagonal, which points at the observer.
@pytest.mark.parametrize("azimuth", [44.93, 45.08])
def test_crest_inside_a_cell_is_located_exactly(tmp_path, azimuth):
    # Cell (i, j) spans frame x and y 2125 to 2150 m, 3 km to the north-east; its raised nodes are the
    # north-west and south-east ones.
    i, j = HALF - 86, HALF + 85
    dem, z = ridge_in_a_cell(tmp_path / "ridge.tif", i, j)
    p = FILM / WIDTH
    theta = math.atan((COLUMN + 0.5 - WIDTH / 2) * p / FOCAL)
    axis = azimuth - math.degrees(theta)
    result = pr.render(str(dem), (0.0, 0.0), azimuth=axis, image_width=WIDTH, max_distance=6000.0)

    d = np.arange(2950.0, 3100.0, 1e-4)
    az = math.radians(azimuth)
    height = bilinear(z, d * math.sin(az), d * math.cos(az))
    eye = BASE + 1.5
    drop = (1 - 0.13) * d * d / (2 * gaussian_radius())
    rows = result.camera.image_height / 2 - FOCAL * (height - eye - drop) / (d * math.cos(theta) * p)
    crest = int(np.argmin(rows))
    # The top lies inside the cell, not at its edge: the brute-force search is then second order.
    assert 0 < crest < d.size - 1 and rows[crest - 1] > rows[crest] < rows[crest + 1]
    assert result.skyline[COLUMN] == pytest.approx(rows[crest], abs=1e-5)
    # Without locating crests the samples alone fall short of it.
    plain = pr.render(str(dem), (0.0, 0.0), azimuth=axis, image_width=WIDTH, max_distance=6000.0,
                      sampling={"refine_peaks": False})
    assert plain.skyline[COLUMN] > rows[crest] + 1e-3
