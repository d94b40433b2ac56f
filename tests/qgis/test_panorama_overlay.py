"""Overlay and compare on a real cylindrical panorama (PROJECTION=cylindrical): the camera
contract carries the projection, a mast lands in the column of its true azimuth, and a
panorama compared with itself shows no change."""
import math

import numpy as np
import pytest
from osgeo import gdal

import perspective_relief as pr
from perspective_relief.camera_metadata import RenderCamera
from tests.overlay import scene


@pytest.fixture(scope="module")
def panorama(tmp_path_factory):
    folder = tmp_path_factory.mktemp("panorama")
    dem = scene.write(folder / "ridge.tif", scene.ridge_heights())
    result = pr.render(str(dem), scene.OBSERVER, azimuth=180.0, focal_length=50.0, image_width=1440,
                       projection="cylindrical", horizontal_fov=360.0, max_distance=6000.0,
                       outputs=("view", "distance"))
    paths = pr.save(result, distance=str(folder / "pano_distance.tif"), view=str(folder / "pano_view.tif"))
    return paths, result


def test_mast_on_a_panorama_lands_at_its_azimuth(qgis_app, panorama, tmp_path):
    import processing
    from qgis.core import QgsFeature, QgsGeometry, QgsVectorLayer

    paths, result = panorama
    camera = RenderCamera.from_raster(paths["distance"])
    assert camera.projection == "cylindrical"
    # A 250 m mast 2.9 km east-north-east, in front of the ridge: its top in the column of its azimuth.
    mast = (scene.OBSERVER[0] + 2500.0, scene.OBSERVER[1] + 1500.0)
    layer = QgsVectorLayer(f"Point?crs=EPSG:{scene.EPSG}&field=h:double", "mast", "memory")
    feature = QgsFeature(layer.fields())
    feature.setGeometry(QgsGeometry.fromWkt(f"POINT ({mast[0]} {mast[1]})"))
    feature.setAttributes([250.0])
    layer.dataProvider().addFeatures([feature])
    results = processing.run("perspective:overlay", {
        "DISTANCE": paths["distance"], "FEATURES": layer, "HEIGHT_FIELD": "h",
        "OUTPUT_LINES": str(tmp_path / "lines.gpkg"), "OUTPUT_POINTS": str(tmp_path / "points.gpkg")})
    points = QgsVectorLayer(results["OUTPUT_POINTS"], "points", "ogr")
    top, = list(points.getFeatures())
    fx, fy = camera.to_frame(*mast)
    azimuth = math.degrees(math.atan2(fx, fy)) % 360.0
    assert top["azimuth_deg"] == pytest.approx(azimuth, abs=1e-9)
    assert top["top_visible"]
    col = camera.film_pixel(top.geometry().asPoint().x(), 0.0)[0]
    azimuths = result.camera.column_azimuths()
    assert abs(((azimuths[int(col)] - azimuth) + 180.0) % 360.0 - 180.0) <= 0.25 + 1e-9  # within a column


def test_panorama_compared_with_itself_shows_no_change(qgis_app, panorama, tmp_path):
    import processing

    paths, _ = panorama
    results = processing.run("perspective:compare", {"EXISTING": paths["distance"], "PROPOSED": paths["distance"],
                                                     "OUTPUT_CHANGE": str(tmp_path / "change.tif")})
    dataset = gdal.Open(results["OUTPUT_CHANGE"])
    change = dataset.ReadAsArray()
    assert change.shape == (panorama[1].camera.image_height, 1440)
    assert not change.any()
