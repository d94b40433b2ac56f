"""Lines of sight that leave the DEM before MAX_DISTANCE: where they leave it (hand-computed on a
square DEM), DEM_EDGE in the metadata, and a warning and OUTPUT_HORIZON's ``truncated`` where the
skyline is the DEM's edge, the terrain still rising there; none where a crest short of the edge is
the skyline."""
import math

import numpy as np
import pytest

import perspective_relief as pr
from perspective_relief import api, frames, raster_io
from tests.rasters import write_geotiff

UTM = 32635
CELL = 20.0
ORIGIN = (490000.0, 3960000.0)  # the DEM's north-west corner; its middle on UTM 35N's central meridian
SIZE = 1001                      # 20 km square
CENTRE = (ORIGIN[0] + 500.5 * CELL, ORIGIN[1] - 500.5 * CELL)


def dem(path, heights):
    return str(write_geotiff(path, heights.astype(np.float32), (ORIGIN[0], CELL, 0.0, ORIGIN[1], 0.0, -CELL), UTM))


def rising_north(path):
    """A plane rising 5 % to the north: from 1.5 m above it, without the earth's curvature, the
    terrain rises in every line of sight north of east and west (tan(e) = 0.05 cos(a) - 1.5 / d)."""
    rows = np.arange(SIZE, dtype=float)[:, None] * np.ones((1, SIZE))
    return dem(path, 300.0 + 0.05 * (500.0 - rows) * CELL)


def test_where_a_line_of_sight_leaves_a_square_dem(tmp_path):
    # From the cell centre 10 010 m from the north and west edges (10 010 m to the north edge at the
    # pixel edge, 9 990 m to the east and south ones): north, east, and toward the north-east corner.
    path = rising_north(tmp_path / "plane.tif")
    info = raster_io.describe(path)
    frame = frames.observer_frame(info.crs_wkt, *CENTRE)
    north = ORIGIN[1] - CENTRE[1]
    east = ORIGIN[0] + SIZE * CELL - CENTRE[0]
    corner = math.degrees(math.atan2(east, north))
    got = api._edge_distances(info, frame, [0.0, 90.0, corner - 1.0, 180.0])
    # The frame (azimuthal equidistant) against UTM on the central meridian: scale 0.9996 there.
    expected = [north, east, north / math.cos(math.radians(corner - 1.0)), ORIGIN[1] - SIZE * CELL - CENTRE[1]]
    assert np.allclose(got, np.abs(expected), rtol=1.5e-3), (got, expected)


def test_a_skyline_at_the_dems_edge_is_warned_of_and_marked_truncated(tmp_path):
    path = rising_north(tmp_path / "plane.tif")
    result = pr.render(path, CENTRE, azimuth=0.0, image_width=120, max_distance=15000.0, curvature=False,
                       outputs=("horizon",))
    horizon = result.horizon
    assert np.all(horizon["truncated"] == 1), horizon["distance_m"]
    # Each column's skyline is where its line of sight leaves the DEM, 10 km north to 11.4 km at the
    # image's edges (28 degrees off the axis), within the two cells the flag allows.
    leave = 10010.0 / np.cos(np.radians((horizon["azimuth_deg"] + 180.0) % 360.0 - 180.0))
    assert np.all(np.abs(horizon["distance_m"] - leave) < 2 * CELL + 0.002 * leave)
    warning = [w for w in result.warnings if w.startswith("DEM: in 120 of the 120 columns the skyline is the "
                                                          "DEM's edge")]
    assert len(warning) == 1 and "give a DEM that covers the view out to MAX_DISTANCE (15000 m)" in warning[0]
    assert result.metadata["DEM_EDGE"].startswith("the lines of sight of 120 of the 120 columns leave the DEM "
                                                  "before MAX_DISTANCE (15000 m), the nearest 100")
    # Short of the edge, nothing to say: the skyline is the terrain at the reach.
    short = pr.render(path, CENTRE, azimuth=0.0, image_width=120, max_distance=8000.0, curvature=False,
                      outputs=("horizon",))
    assert "DEM_EDGE" not in short.metadata and not any(w.startswith("DEM:") for w in short.warnings)
    assert np.all(short.horizon["truncated"] == 1) and np.allclose(short.horizon["distance_m"], 8000.0)


def test_a_crest_short_of_the_edge_is_the_skyline_with_no_warning(tmp_path):
    # A 60 m wall 2 km north on flat ground: the lines of sight leave the DEM 10 km north (DEM_EDGE
    # says so), but the wall is every column's skyline.
    heights = np.full((SIZE, SIZE), 300.0)
    heights[399:401, :] = 360.0
    path = dem(tmp_path / "wall.tif", heights)
    result = pr.render(path, CENTRE, azimuth=0.0, image_width=120, max_distance=15000.0, outputs=("horizon",))
    assert np.all(result.horizon["truncated"] == 0)
    assert result.metadata["DEM_EDGE"].endswith("the skyline is the DEM's edge in 0")
    assert not any(w.startswith("DEM:") for w in result.warnings)


@pytest.mark.parametrize("azimuth", [0.0, 137.0, 300.0])
def test_a_panorama_finds_the_edge_all_round(tmp_path, azimuth):
    path = rising_north(tmp_path / "plane.tif")
    info = raster_io.describe(path)
    frame = frames.observer_frame(info.crs_wkt, *CENTRE)
    around = np.arange(0.0, 360.0, 0.5) + azimuth
    got = api._edge_distances(info, frame, around)
    assert np.all(np.isfinite(got)) and got.min() > 9950.0 and got.max() < 10010.0 * math.sqrt(2) * 1.002
