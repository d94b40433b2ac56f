"""Where the terrain at which a column's march ends stands within half a pixel of its skyline (the
core's skyline_end, OUTPUT_HORIZON's ``truncated``): at the reach, where nodata begins, or where the
line of sight leaves the DEM, each on terrain rising into it; a crest above all the terrain beyond it
is not. A skyline at the DEM's edge is warned of and recorded (DEM_EDGE), on projected and geographic
DEMs, where the march reaches the edge and where it stops before it as nothing known ahead rises."""
import numpy as np
import pytest

import perspective_relief as pr
from tests.rasters import write_geotiff

UTM = 32635
CELL = 20.0
ORIGIN = (490000.0, 3960000.0)  # the DEM's north-west corner
SIZE = 1001                      # 20 km square
CENTRE = (ORIGIN[0] + 500.5 * CELL, ORIGIN[1] - 500.5 * CELL)


def dem(path, heights, nodata=None):
    return str(write_geotiff(path, heights.astype(np.float32), (ORIGIN[0], CELL, 0.0, ORIGIN[1], 0.0, -CELL), UTM,
                             nodata=nodata))


def rising_north():
    """A plane rising 5 % to the north: from 1.5 m above it, without the earth's curvature, the
    terrain rises in every line of sight north of east and west (tan(e) = 0.05 cos(a) - 1.5 / d)."""
    rows = np.arange(SIZE, dtype=float)[:, None] * np.ones((1, SIZE))
    return 300.0 + 0.05 * (500.0 - rows) * CELL


def horizon(path, **kwargs):
    options = dict(azimuth=0.0, image_width=120, curvature=False, outputs=("horizon",))
    return pr.render(path, CENTRE, **{**options, **kwargs})


def test_the_terrain_at_the_reach_ends_the_march(tmp_path):
    result = horizon(dem(tmp_path / "plane.tif", rising_north()), max_distance=8000.0)
    assert np.all(result.horizon["truncated"] == 1) and np.allclose(result.horizon["distance_m"], 8000.0)
    assert "DEM_EDGE" not in result.metadata and not any(w.startswith("DEM:") for w in result.warnings)


def test_a_skyline_at_the_dems_edge_is_marked_warned_of_and_recorded(tmp_path):
    result = horizon(dem(tmp_path / "plane.tif", rising_north()), max_distance=15000.0)
    assert np.all(result.horizon["truncated"] == 1)
    # Each column's skyline is the terrain where its line of sight leaves the DEM, 10 010 m north (the
    # outermost cell centres 10 000 m) to 11.4 km at the image's edges (28 degrees off the axis): the
    # last node of the level of detail read there, at most two of its cells (80 m at 11 km) short.
    azimuth = np.radians((result.horizon["azimuth_deg"] + 180.0) % 360.0 - 180.0)
    last_centre = 10000.0 / np.cos(azimuth)
    assert np.all(result.horizon["distance_m"] >= last_centre - 2 * 80.0 / np.cos(azimuth))
    assert np.all(result.horizon["distance_m"] <= (10010.0 + CELL) / np.cos(azimuth))
    fact = ("in 120 of the 120 columns the terrain where the line of sight leaves the DEM, before the reach, "
            "stands as high as the skyline (within half a pixel)")
    assert result.warnings == [f"DEM: {fact}, so the true skyline may lie beyond the DEM (OUTPUT_HORIZON's "
                               "truncated); give a DEM that reaches farther there (MAX_DISTANCE is 15000 m)"]
    assert result.metadata["DEM_EDGE"] == fact


def test_a_crest_short_of_the_end_is_not_marked(tmp_path):
    # A 60 m wall 2 km north on flat ground: the lines of sight leave the DEM 10 km north, but the
    # wall is every column's skyline.
    heights = np.full((SIZE, SIZE), 300.0)
    heights[399:401, :] = 360.0
    result = horizon(dem(tmp_path / "wall.tif", heights), max_distance=15000.0)
    assert np.all(result.horizon["truncated"] == 0)
    assert "DEM_EDGE" not in result.metadata and not any(w.startswith("DEM:") for w in result.warnings)


def test_where_nodata_begins_is_marked_but_not_taken_for_the_dems_edge(tmp_path):
    # The rising plane with a nodata collar over its northern 3 km (rows 0-149): the terrain ends 7 km
    # north, inside the DEM; what lies above is a gap or sky by the gap rule, and no DEM edge is warned of.
    heights = rising_north()
    heights[:150, :] = -9999.0
    result = horizon(dem(tmp_path / "collar.tif", heights, nodata=-9999.0), max_distance=15000.0)
    assert np.all(result.horizon["truncated"] == 1)
    assert np.all(result.horizon["distance_m"] < 7100.0 / np.cos(np.radians(29.0)))
    assert "DEM_EDGE" not in result.metadata and not any(w.startswith("DEM: in ") for w in result.warnings)


@pytest.mark.parametrize("observer_row, edge", [(3, True), (50, False)])
def test_a_geographic_dem_and_an_observer_by_its_edge(tmp_path, observer_row, edge):
    # A 10 x 10 degree geographic DEM at 40 to 50 N rising north (2 m a row of 0.01 degrees); the
    # observer 3.5 rows (3.9 km) from its north edge sees the edge as every column's skyline, where the
    # march stops as nothing known ahead rises above it; 50.5 rows (56 km) off, the terrain at the
    # 15 km reach.
    n = 1000
    rows = np.arange(n, dtype=float)[:, None] * np.ones((1, n))
    heights = (200.0 + 2.0 * (n - rows)).astype(np.float32)
    path = str(write_geotiff(tmp_path / "geo.tif", heights, (5.0, 0.01, 0.0, 50.0, 0.0, -0.01), 4326))
    observer = (10.005, 50.0 - (observer_row + 0.5) * 0.01)
    result = pr.render(path, observer, azimuth=0.0, image_width=90, curvature=False, max_distance=15000.0,
                       outputs=("horizon",))
    assert np.all(result.horizon["truncated"] == 1)
    warned = any(w.startswith("DEM: in 90 of the 90 columns the terrain where the line of sight leaves the DEM")
                 for w in result.warnings)
    assert warned == edge and ("DEM_EDGE" in result.metadata) == edge, result.warnings
    if not edge:
        assert np.allclose(result.horizon["distance_m"], 15000.0)


def test_terrain_over_the_frames_top_is_warned_of_and_marked_truncated(tmp_path):
    # A slope rising at 45 degrees from 100 m north of the observer: above the frame's top edge (19.4
    # degrees up, 12 mm over 34 mm) in every column; the horizon's elevations are the frame's.
    rows = np.arange(SIZE, dtype=float)[:, None] * np.ones((1, SIZE))
    north = (500.0 - rows) * CELL
    heights = 300.0 + np.maximum(0.0, north - 100.0)
    result = horizon(dem(tmp_path / "slope.tif", heights), max_distance=5000.0, curvature=True)
    assert np.all(result.horizon["truncated"] == 1)
    warning = [w for w in result.warnings if w.startswith("FOCAL_LENGTH: the terrain reaches the image's top edge in "
                                                          "120 of the 120 columns")]
    assert len(warning) == 1 and "a shorter FOCAL_LENGTH" in warning[0]
    # A plain view says nothing of it.
    plain = horizon(dem(tmp_path / "plane.tif", rising_north()), max_distance=8000.0)
    assert not any(w.startswith("FOCAL_LENGTH:") for w in plain.warnings)


@pytest.mark.parametrize("n, azimuth", [(1005, 90.0), (1007, 180.0)])
def test_a_coarse_level_past_the_dems_edge_still_tells_the_edge(tmp_path, n, azimuth):
    # n cells a side, n not a multiple of 4: a level of 4 or 8 cells a node holds nodes past the DEM's
    # last cells on its east and south sides. A line of sight that leaves the DEM there has left it (3),
    # not met nodata (2): every column's skyline at 60 px (a coarse level at 10 km) is the edge of the
    # terrain rising toward it, and DEM_EDGE counts them all (it counted 2 of 60, taking them for nodata).
    rows = np.arange(n, dtype=float)[:, None] * np.ones((1, n))
    rising = (rows.T - n // 2) if azimuth == 90.0 else (rows - n // 2)
    path = dem(tmp_path / "odd.tif", 300.0 + 0.05 * rising * CELL)
    centre = (ORIGIN[0] + (n // 2 + 0.5) * CELL, ORIGIN[1] - (n // 2 + 0.5) * CELL)
    result = pr.render(path, centre, azimuth=azimuth, image_width=60, curvature=False, max_distance=15000.0,
                       outputs=("horizon",))
    assert result.levels > 1 and "lod=True" in result.metadata["SAMPLING"]  # the core's levels of detail
    assert np.all(result.horizon["truncated"] == 1)
    assert result.metadata["DEM_EDGE"].startswith("in 60 of the 60 columns"), result.metadata.get("DEM_EDGE")
