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
