"""A cone at a known place: its apex lands where the collinearity equations put it.

The DEM is in the observer's own azimuthal equidistant CRS, so frame and DEM
coincide and the cone's apex sits exactly on a DEM node.
"""
import math

import numpy as np
import pytest

import perspective_relief as pr
from tests.rasters import write_geotiff

LAT, LON = 35.30, 24.00
AEQD = f"+proj=aeqd +lat_0={LAT} +lon_0={LON} +datum=WGS84 +units=m +no_defs"
CELL = 25.0
HALF = 200  # nodes either side of the observer: a 10 km square


def cone_dem(path, apex_xy, apex_height, slope, base=300.0):
    n = 2 * HALF + 1
    coords = (np.arange(n) - HALF) * CELL
    x, y = np.meshgrid(coords, -coords)
    r = np.hypot(x - apex_xy[0], y - apex_xy[1])
    z = np.maximum(base, apex_height - slope * r).astype(np.float32)
    geotransform = (-(HALF + 0.5) * CELL, CELL, 0.0, (HALF + 0.5) * CELL, 0.0, -CELL)
    return write_geotiff(path, z, geotransform, AEQD)


def gaussian_radius():
    a, b = 6378137.0, 6356752.314245179
    e2 = 1 - b * b / (a * a)
    w2 = 1 - e2 * math.sin(math.radians(LAT)) ** 2
    return a * math.sqrt(1 - e2) / w2


@pytest.mark.parametrize("sampling", [None, "reference"])
@pytest.mark.parametrize("column, distance, axis", [(600, 3000.0, 20.0), (137, 4200.0, 300.0), (1000, 2000.0, 135.0)])
def test_cone_apex_projects_by_collinearity(tmp_path, column, distance, axis, sampling):
    width = 1201
    focal, film = 34.0, 36.0
    p = film / width
    theta = math.atan((column + 0.5 - width / 2) * p / focal)
    azimuth = math.radians(axis) + theta
    # Put the apex on the node nearest the column's line of sight, then aim the
    # camera so that the column passes exactly through that node.
    node = (round(distance * math.sin(azimuth) / CELL) * CELL, round(distance * math.cos(azimuth) / CELL) * CELL)
    d = math.hypot(*node)
    axis = (math.degrees(math.atan2(*node) - theta)) % 360.0
    apex_height, slope = 900.0, 1.0
    dem = cone_dem(tmp_path / "cone.tif", node, apex_height, slope)
    options = pr.api.REFERENCE_SAMPLING if sampling == "reference" else None
    result = pr.render(str(dem), (0.0, 0.0), azimuth=axis, image_width=width, max_distance=6000.0,
                       sampling=options)
    ground = 300.0
    eye = ground + 1.5
    drop = (1 - 0.13) * d * d / (2 * gaussian_radius())
    # Collinearity: u = d cos(theta) along the axis, y = f dz / u on the film.
    u = d * math.cos(theta)
    row = result.camera.image_height / 2 - focal * (apex_height - eye - drop) / (u * p)
    # The default sampling locates a crest between samples exactly on the bilinear surface (here at
    # the apex node), so it agrees to rounding; the reference only samples, every 0.03 cells.
    assert result.skyline[column] == pytest.approx(row, abs=0.05 if sampling else 1e-6)
    top = int(math.ceil(result.skyline[column] - 0.5))
    assert result.distance[top, column] == pytest.approx(d, abs=CELL / 2)
    # Neighbouring columns see lower flanks of the cone.
    assert result.skyline[column - 1] > result.skyline[column]
    assert result.skyline[column + 1] > result.skyline[column]
