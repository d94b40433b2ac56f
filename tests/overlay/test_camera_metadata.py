"""The camera contract: a render's rasters carry their camera, and RenderCamera reads
it back and projects exactly as the renderer did."""
import math

import numpy as np
import pytest
from osgeo import gdal

from perspective_relief import ParameterError, raster_io
from perspective_relief.camera_metadata import REQUIRED_KEYS, RenderCamera
from tests.overlay import scene
from tests.rasters import write_geotiff


def test_reads_every_key_of_a_render(ridge_render):
    distance, view, dem = ridge_render
    camera = RenderCamera.from_raster(distance)
    assert camera.projection == "planar"
    assert (camera.image_width, camera.image_height) == (1200, 800)
    assert camera.focal_length == 100.0 and camera.film_width == 36.0 and camera.film_height == 24.0
    assert camera.azimuth == 0.0 and camera.observer_height == 1.5 and camera.curvature
    assert camera.ground_height == pytest.approx(scene.PLAIN, abs=1e-3)
    assert (camera.observer_x, camera.observer_y) == scene.OBSERVER
    assert camera.dem == str(dem) and camera.dem_band == 1 and len(camera.distance_breaks) == 15
    assert camera.film_geotransform() == gdal.Open(str(distance)).GetGeoTransform()
    assert RenderCamera.from_raster(view) == camera  # every output carries the same camera


def test_ridge_crest_projects_onto_the_rendered_skyline(ridge_render):
    """Along every column the first terrain row of the distance raster is the crest's projected row."""
    distance, _, _ = ridge_render
    camera = RenderCamera.from_raster(distance)
    terrain = raster_io.read_window(str(distance), 1, raster_io.Window(0, 0, 1200, 800))
    for col in (5, 300, 601, 1000, 1194):
        azimuth, _ = camera.ray(col + 0.5, 400.0)
        d = scene.crest_on_azimuth(camera, azimuth)
        fx, fy = d * math.sin(math.radians(azimuth)), d * math.cos(math.radians(azimuth))
        c, row, _, front = camera.project_frame(fx, fy, scene.PLAIN + scene.RIDGE_HEIGHT)
        assert front and c == pytest.approx(col + 0.5, abs=1e-6)
        first = int(np.argmax(np.isfinite(terrain[:, col])))
        # the pixel holds terrain when the crest is above its centre
        assert first == int(math.floor(row + 0.5)), (col, row, first)


def test_ray_and_point_at_invert_project(ridge_render):
    distance, _, _ = ridge_render
    camera = RenderCamera.from_raster(distance)
    terrain = raster_io.read_window(str(distance), 1, raster_io.Window(0, 0, 1200, 800))
    rows, cols = np.nonzero(np.isfinite(terrain))
    pick = np.linspace(0, len(rows) - 1, 400).astype(int)
    col, row = cols[pick] + 0.5, rows[pick] + 0.5
    x, y, z = camera.point_at(col, row, terrain[rows[pick], cols[pick]])
    c2, r2, d2, front = camera.project(x, y, z)
    assert front.all()
    assert np.abs(c2 - col).max() < 1e-6 and np.abs(r2 - row).max() < 1e-6
    assert np.abs(d2 - terrain[rows[pick], cols[pick]]).max() < 1e-3
    # what each pixel shows lies on the DEM's surface (the plain or the ridge's slopes)
    gx, gy = camera.to_frame(x, y)
    north = np.asarray(y) - scene.CREST_Y
    surface = scene.PLAIN + scene.RIDGE_HEIGHT * np.maximum(0.0, 1.0 - np.abs(north) / scene.RIDGE_HALF_WIDTH)
    assert np.abs(z - surface).max() < 0.5


def test_a_raster_without_camera_names_the_parameter(tmp_path):
    plain = write_geotiff(tmp_path / "plain.tif", np.zeros((10, 10), np.float32), (0, 1, 0, 10, 0, -1), 32635)
    with pytest.raises(ParameterError, match=r"^EXISTING: .*has no camera metadata; give a distance raster "
                                             r"written by perspective:render"):
        RenderCamera.from_raster(plain, key="EXISTING")


def test_missing_keys_are_named(ridge_render):
    metadata = raster_io.read_metadata(str(ridge_render[0]))
    del metadata["FOCAL_LENGTH_MM"], metadata["AZIMUTH"]
    with pytest.raises(ParameterError, match=r"^DISTANCE: .*lacks the camera metadata AZIMUTH, FOCAL_LENGTH_MM"):
        RenderCamera.from_metadata(metadata)


def _cylindrical(metadata, fov):
    out = dict(metadata)
    f = float(out["FOCAL_LENGTH_MM"])
    width_mm = f * math.radians(fov)
    out.update(PROJECTION="cylindrical", HORIZONTAL_FOV_DEG=f"{fov:.6f}", IMAGE_WIDTH="3600", IMAGE_HEIGHT="400",
               PIXEL_MM=f"{width_mm / 3600:.12g}", FILM_WIDTH_MM=f"{width_mm:.12g}")
    return out


def test_cylindrical_columns_are_true_azimuths(ridge_render):
    """A 360-degree cylinder: the column of every azimuth is W/2 + f (azimuth - axis) / p, wrapped."""
    metadata = raster_io.read_metadata(str(ridge_render[0]))
    metadata["AZIMUTH"] = "30"
    camera = RenderCamera.from_metadata(_cylindrical(metadata, 360.0))
    assert camera.projection == "cylindrical" and camera.horizontal_fov == 360.0
    azimuths = np.arange(0.0, 360.0, 7.5)
    fx, fy = 1000.0 * np.sin(np.radians(azimuths)), 1000.0 * np.cos(np.radians(azimuths))
    col, row, d, front = camera.project_frame(fx, fy, camera.eye_elevation + camera.drop(1000.0))
    expected = (1800.0 + (((azimuths - 30.0 + 180.0) % 360.0) - 180.0) * 10.0)
    assert front.all() and np.abs(col - expected).max() < 1e-6
    assert np.abs(row - 200.0).max() < 1e-9  # on the eye's level once the drop is added
    back, elevation = camera.ray(col, row)
    assert np.abs(((back - azimuths + 180.0) % 360.0) - 180.0).max() < 1e-9
    assert np.abs(elevation).max() < 1e-9
    # a row is f tan(elevation): 100 m up at 1 km
    _, row_up, _, _ = camera.project_frame(0.0, 1000.0, camera.eye_elevation + camera.drop(1000.0) + 100.0)
    assert row_up == pytest.approx(200.0 - camera.focal_length * 0.1 / camera.pixel_mm, abs=1e-9)


def test_solid_angles_add_up(ridge_render):
    camera = RenderCamera.from_raster(ridge_render[0])
    half_w = math.atan(18.0 / 100.0)
    half_h = 12.0 / 100.0
    # the solid angle of a rectangle on a planar film: 4 asin(sin(a) sin(b)) with tan a = w/2f, tan b = h/2f
    expected = 4.0 * math.asin(math.sin(half_w) * math.sin(math.atan(half_h)))
    assert camera.pixel_solid_angle().sum() == pytest.approx(expected, rel=1e-5)
    metadata = _cylindrical(raster_io.read_metadata(str(ridge_render[0])), 360.0)
    cylinder = RenderCamera.from_metadata(metadata)
    # a full cylinder between elevations +-e covers 4 pi sin(e)
    e = math.atan(200 * cylinder.pixel_mm / cylinder.focal_length)
    assert cylinder.pixel_solid_angle().sum() == pytest.approx(4.0 * math.pi * math.sin(e), rel=1e-5)


def test_camera_differences_name_the_setting(ridge_render):
    metadata = raster_io.read_metadata(str(ridge_render[0]))
    camera = RenderCamera.from_metadata(metadata)
    assert camera.differences(RenderCamera.from_metadata(dict(metadata, DEM="/elsewhere/proposed.tif"))) == []
    other = RenderCamera.from_metadata(dict(metadata, AZIMUTH="1.5", FOCAL_LENGTH_MM="50"))
    assert [name for name, _, _ in camera.differences(other)] == ["AZIMUTH", "FOCAL_LENGTH_MM"]
    with pytest.raises(ParameterError, match=r"^PROPOSED: was rendered with another camera than EXISTING: "
                                             r"AZIMUTH 1.5 instead of 0; FOCAL_LENGTH_MM 50 instead of 100"):
        camera.require_same(other, "PROPOSED", "EXISTING")
    assert set(REQUIRED_KEYS) <= set(metadata)
