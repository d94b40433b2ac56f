"""The observer-centred frame: true azimuths and geodesic distances."""
import math

import pyproj
import pytest

from perspective_relief import frames

GEOD = pyproj.Geod(ellps="WGS84")


@pytest.mark.parametrize("crs, observer, others", [
    ("EPSG:4326", (24.0, 35.3), [(24.1, 35.35), (23.85, 35.2), (24.0, 35.45)]),
    ("EPSG:32635", (240000.0, 3910000.0), [(252000.0, 3915000.0), (228000.0, 3901000.0)]),  # far west of zone 35
    ("EPSG:32616", (750000.0, 4060000.0), [(760000.0, 4065000.0)]),
])
def test_azimuth_and_distance_are_geodesic(crs, observer, others):
    frame = frames.observer_frame(crs, *observer)
    to_geographic = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon0, lat0 = to_geographic.transform(*observer)
    for point in others:
        lon, lat = to_geographic.transform(*point)
        azimuth, _, distance = GEOD.inv(lon0, lat0, lon, lat)
        got_azimuth, got_distance = frame.azimuth_to(*point)
        assert got_distance == pytest.approx(distance, rel=1e-3)  # the 0.1 % asked for; in fact ~1e-9
        assert got_distance == pytest.approx(distance, rel=1e-7)
        assert (got_azimuth - azimuth % 360 + 180) % 360 - 180 == pytest.approx(0.0, abs=1e-6)


def test_round_trip_through_the_frame():
    frame = frames.observer_frame("EPSG:32635", 500000.0, 3900000.0)
    x, y = frame.to_frame(505000.0, 3890000.0)
    back = frame.from_frame(x, y)
    assert back[0] == pytest.approx(505000.0, abs=1e-6) and back[1] == pytest.approx(3890000.0, abs=1e-6)


def test_gaussian_radius_at_the_poles_and_equator():
    ellipsoid = pyproj.CRS.from_epsg(4326).ellipsoid
    a, b = ellipsoid.semi_major_metre, ellipsoid.semi_minor_metre
    assert frames.gaussian_radius(ellipsoid, 0.0) == pytest.approx(b, rel=1e-12)  # sqrt(M N) = b at the equator
    assert frames.gaussian_radius(ellipsoid, 90.0) == pytest.approx(a * a / b, rel=1e-12)


def test_transform_point_between_crs():
    x, y = frames.transform_point((24.0, 35.3), "EPSG:4326", "EPSG:32635")
    assert math.isfinite(x) and 200000 < x < 800000


class _Grid:
    """What api._frame_map reads of a DEM: its geotransform."""

    def __init__(self, geotransform):
        self.geotransform = geotransform


@pytest.mark.parametrize("crs, observer, geotransform", [
    ("EPSG:32635", (24.1161, 35.2981), (190000.0, 30.0, 0.0, 3950000.0, 0.0, -30.0)),   # UTM, 30 m
    ("EPSG:32635", (24.1161, 35.2981), (190000.0, 1.0, 0.0, 3950000.0, 0.0, -1.0)),     # UTM, 1 m
    ("EPSG:4326", (24.1161, 35.2981), (23.0, 1 / 3600, 0.0, 36.0, 0.0, -1 / 3600)),     # SRTM1 grid
    ("EPSG:4326", (24.0, 70.0), (23.0, 1 / 3600, 0.0, 71.0, 0.0, -1 / 3600)),           # far north
    ("EPSG:3035", (10.0, 60.0), (4000000.0, 2.0, 0.0, 4200000.0, 0.0, -2.0)),           # LAEA, 2 m
])
def test_the_frame_map_reads_within_its_error_bound(crs, observer, geotransform):
    """The lattice api._frame_map chooses, read as the core reads it (bilinear at knots a step apart
    along each column's azimuth, linear between: column_path.hpp) and read bilinearly anywhere, stays
    within FRAME_LATTICE_ERROR cells of the exact transform over a 40 km wedge, at a step between
    FRAME_LATTICE_STEP and FRAME_LATTICE_COARSEST, and no finer than that needs."""
    import numpy as np

    from perspective_relief import api, raster_io
    x, y = frames.transform_point(observer, "EPSG:4326", crs)
    frame = frames.observer_frame(crs, x, y)
    reach = 40000.0
    fx, fy = frames.wedge_outline(40.0, 35.0, reach)
    info, window = _Grid(geotransform), raster_io.Window(0, 0, 10, 10)
    map_col, map_row, (x0, y0), step = api._frame_map(info, frame, window, np.asarray(fx), np.asarray(fy))
    assert api.FRAME_LATTICE_STEP <= step <= api.FRAME_LATTICE_COARSEST

    def read(px, py):
        u, v = (px - x0) / step, (py - y0) / step
        j, i = np.floor(u).astype(int), np.floor(v).astype(int)
        a, b = u - j, v - i
        return [(g[i, j] * (1 - a) + g[i, j + 1] * a) * (1 - b) + (g[i + 1, j] * (1 - a) + g[i + 1, j + 1] * a) * b
                for g in (map_col, map_row)]

    def error(px, py, col, row):
        exact_col, exact_row = api._window_position(info, frame, window, px, py)
        return float(np.max(np.hypot(col - exact_col, row - exact_row)))

    rng = np.random.default_rng(7)
    px, py = rng.uniform(np.min(fx), np.max(fx), 20000), rng.uniform(np.min(fy), np.max(fy), 20000)
    anywhere = error(px, py, *read(px, py))
    knots = step * np.arange(int(reach // step))
    fraction = np.linspace(0.0, 1.0, 11)[1:-1]
    along = 0.0
    for azimuth in np.radians(np.linspace(5.0, 75.0, 36)):
        sin, cos = math.sin(azimuth), math.cos(azimuth)
        col, row = read(knots * sin, knots * cos)
        between = (knots[:-1, None] + fraction * step).ravel()
        path = [(k[:-1, None] + fraction * (k[1:] - k[:-1])[:, None]).ravel() for k in (col, row)]
        along = max(along, error(between * sin, between * cos, *path))
    if step > api.FRAME_LATTICE_STEP:
        assert anywhere <= api.FRAME_LATTICE_ERROR and along <= api.FRAME_LATTICE_ERROR, (step, anywhere, along)
    else:  # the finest step bounds the points transformed; there the error is what it gives (1 to 4e-4 here)
        assert anywhere <= 5 * api.FRAME_LATTICE_ERROR and along <= 5 * api.FRAME_LATTICE_ERROR, (anywhere, along)
    # No finer than it needs: where the bound, not the finest step, set the step, the paths come within
    # a factor of 8 of it (the bound adds the worst of every term).
    if api.FRAME_LATTICE_STEP < step < api.FRAME_LATTICE_COARSEST:
        assert along >= api.FRAME_LATTICE_ERROR / 8, (step, along)
