"""A flat plane: the horizon row follows the curvature and refraction formula.

For an eye h above a plane, ground at map distance d appears at tan(e) =
-(h/d + c d), c = (1 - k) / 2R, whose highest value is at d* = sqrt(h / c),
or at the reach D when d* > D. In column theta the horizon is at row
H/2 + f tan(e) / (p cos theta), p the pixel side.
"""
import math

import numpy as np
import pyproj
import pytest

import perspective_relief as pr
from tests.rasters import write_geotiff

UTM = 32635
CELL = 200.0
SIZE = 301  # 60 km square


@pytest.fixture(scope="module")
def plane(tmp_path_factory):
    path = tmp_path_factory.mktemp("plane") / "plane.tif"
    heights = np.full((SIZE, SIZE), 812.0, dtype=np.float32)
    return write_geotiff(path, heights, (470000.0, CELL, 0.0, 3930000.0, 0.0, -CELL), UTM)


CENTRE = (470000.0 + CELL * SIZE / 2, 3930000.0 - CELL * SIZE / 2)


def gaussian_radius(latitude):
    ellipsoid = pyproj.CRS.from_epsg(UTM).ellipsoid
    a, b = ellipsoid.semi_major_metre, ellipsoid.semi_minor_metre
    e2 = 1 - b * b / (a * a)
    w2 = 1 - e2 * math.sin(math.radians(latitude)) ** 2
    return a * math.sqrt(1 - e2) / w2


def expected_horizon(result, height, reach, refraction, curvature=True):
    camera = result.camera
    latitude = float(result.metadata["OBSERVER_LATITUDE"])
    c = (1 - refraction) / (2 * gaussian_radius(latitude)) if curvature else 0.0
    d = min(math.sqrt(height / c), reach) if c > 0 else reach
    tan_e = -(height / d + c * d)
    p = camera.pixel_mm
    x = (np.arange(camera.image_width) + 0.5 - camera.image_width / 2) * p
    cos_theta = np.cos(np.arctan(x / camera.focal_length))
    return camera.image_height / 2 - camera.focal_length * tan_e / (p * cos_theta)


@pytest.mark.parametrize("height, reach, refraction", [
    (1.5, 15000.0, 0.13),    # horizon inside the reach: d* = 4.7 km
    (1.5, 15000.0, 0.0),     # no refraction
    (200.0, 15000.0, 0.13),  # horizon cut by the reach
    (40.0, 20000.0, 0.13),
])
def test_plane_horizon_follows_curvature_formula(plane, height, reach, refraction):
    result = pr.render(str(plane), CENTRE, azimuth=33.0, observer_height=height, max_distance=reach,
                       refraction=refraction, image_width=601)
    expected = expected_horizon(result, height, reach, refraction)
    # Tolerance: 0.01 px; the plane is exact under bilinear reads, so only the
    # sampling of distances (refined around the crest) and float32 heights err.
    np.testing.assert_allclose(result.skyline, expected, atol=0.01)
    top = np.ceil(expected - 0.5).astype(int)
    rows = np.arange(result.camera.image_height)[:, None]
    ground = result.classes > 0
    np.testing.assert_array_equal(ground, rows >= top[None, :])
    assert np.all(np.isnan(result.distance[~ground]))
    assert np.all(result.distance[ground] > 0)


@pytest.mark.parametrize("height", [1.5, 200.0])
def test_reference_sampling_agrees_with_the_formula(plane, height):
    result = pr.render(str(plane), CENTRE, azimuth=33.0, observer_height=height, image_width=301,
                       sampling=pr.api.REFERENCE_SAMPLING)
    np.testing.assert_allclose(result.skyline, expected_horizon(result, height, 15000.0, 0.13), atol=0.05)


def test_plane_without_curvature_reaches_the_far_edge(plane):
    result = pr.render(str(plane), CENTRE, azimuth=200.0, observer_height=1.5, max_distance=12000.0,
                       curvature=False, image_width=401)
    expected = expected_horizon(result, 1.5, 12000.0, 0.13, curvature=False)
    np.testing.assert_allclose(result.skyline, expected, atol=0.01)
    top = np.ceil(expected - 0.5).astype(int)
    rows = np.arange(result.camera.image_height)[:, None]
    np.testing.assert_array_equal(result.classes > 0, rows >= top[None, :])


def test_plane_distances_follow_the_line_of_sight(plane):
    """Below the horizon, each pixel's distance is where its line of sight meets the plane."""
    height = 10.0
    result = pr.render(str(plane), CENTRE, azimuth=90.0, observer_height=height, max_distance=15000.0,
                       curvature=False, image_width=301)
    camera = result.camera
    p = camera.pixel_mm
    column = camera.image_width // 2  # the centre column looks along the axis
    rows = np.arange(camera.image_height // 2 + 5, camera.image_height)
    tan_depression = ((rows + 0.5) - camera.image_height / 2) * p / camera.focal_length
    expected = height / tan_depression
    inside = expected < 15000.0
    # Tolerance 0.5 %: distances are interpolated linearly between samples whose
    # spacing is one pixel's angle times the distance.
    np.testing.assert_allclose(result.distance[rows[inside], column], expected[inside], rtol=5e-3)


def test_a_schedule_too_long_to_keep_is_generated_column_by_column(plane):
    """Uniform 1 cm steps to 15 km are 1.5 million a column, more than the 2^20 the core keeps in one
    table for all columns: each column then generates its own steps, and the horizon is the same."""
    sampling = {"schedule": "uniform", "max_step_cells": 0.01 / CELL, "refine_peaks": False, "lod": False,
                "early_exit": False}
    result = pr.render(str(plane), CENTRE, azimuth=33.0, observer_height=1.5, image_width=5, sampling=sampling)
    assert result.samples > 5 * 2 ** 20
    np.testing.assert_allclose(result.skyline, expected_horizon(result, 1.5, 15000.0, 0.13), atol=0.05)
