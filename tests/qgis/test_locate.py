"""``perspective:locate`` through ``processing.run``: points digitised at known pixel centres of a
view come back at the ``OUTPUT_GROUND`` values of those pixels; a point on the sky is flagged."""
import numpy as np
import pytest
from osgeo import gdal

from tests.qgis import terrain
from tests.rasters import write_geotiff


def film_point_layer(points):
    """A memory point layer with no CRS (film millimetres) holding `points` and a `name` field."""
    from qgis.core import QgsFeature, QgsField, QgsGeometry, QgsPointXY, QgsVectorLayer
    from qgis.PyQt.QtCore import QVariant

    from qgis.core import QgsCoordinateReferenceSystem

    layer = QgsVectorLayer("Point", "digitised", "memory")
    layer.setCrs(QgsCoordinateReferenceSystem())  # no CRS: film millimetres
    provider = layer.dataProvider()
    provider.addAttributes([QgsField("name", QVariant.String)])
    layer.updateFields()
    features = []
    for name, (x, y) in points.items():
        feature = QgsFeature(layer.fields())
        feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(x, y)))
        feature.setAttributes([name])
        features.append(feature)
    provider.addFeatures(features)
    return layer


def test_locate_returns_the_ground_of_the_pixels(qgis_app, tmp_path):
    import processing

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    rendered = processing.run("perspective:render", {
        "DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER), "TARGET": terrain.lonlat_arg(terrain.TARGET),
        "IMAGE_WIDTH": 240, "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None,
        "OUTPUT_DISTANCE": str(tmp_path / "distance.tif"), "OUTPUT_GROUND": str(tmp_path / "ground.tif")})
    distance_ds = gdal.Open(rendered["OUTPUT_DISTANCE"])
    geotransform = distance_ds.GetGeoTransform()
    distance = distance_ds.ReadAsArray()
    ground_ds = gdal.Open(rendered["OUTPUT_GROUND"])
    ground = ground_ds.ReadAsArray()
    pixels = {"foreground": (150, 120), "hill": (110, 60), "ridge": (int(np.argmax(np.isfinite(distance[:, 200]))) + 2, 200),
              "sky": (0, 5)}
    assert np.isfinite(distance[pixels["ridge"]]) and not np.isfinite(distance[pixels["sky"]])
    film = {name: (geotransform[0] + (c + 0.5) * geotransform[1], geotransform[3] + (r + 0.5) * geotransform[5])
            for name, (r, c) in pixels.items()}
    located = processing.run("perspective:locate", {"POINTS": film_point_layer(film),
                                                    "DISTANCE": rendered["OUTPUT_DISTANCE"],
                                                    "OUTPUT": "memory:located"})["OUTPUT"]
    assert located.crs().postgisSrid() == terrain.EPSG
    by_name = {f["name"]: f for f in located.getFeatures()}
    for name, (r, c) in pixels.items():
        feature = by_name[name]
        if name == "sky":
            assert feature["on_sky"] is True or feature["on_sky"] == 1
            assert feature.geometry().isNull()
            assert feature["elevation_deg"] > -90
            continue
        point = feature.geometry().constGet()
        x, y, z = ground[:, r, c]
        assert point.x() == pytest.approx(x, abs=0.01) and point.y() == pytest.approx(y, abs=0.01)  # 1 cm
        assert feature["z"] == pytest.approx(z, abs=0.01)
        assert feature["distance_m"] == pytest.approx(float(distance[r, c]), rel=1e-6)
        assert not feature["on_sky"]


def test_locate_refuses_a_raster_without_a_camera(qgis_app, tmp_path):
    import processing
    from qgis.core import QgsProcessingException

    plain = write_geotiff(tmp_path / "plain.tif", np.zeros((4, 4), np.float32), (0, 1, 0, 4, 0, -1), 32635)
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:locate", {"POINTS": film_point_layer({"a": (0.0, 0.0)}), "DISTANCE": str(plain),
                                              "OUTPUT": "memory:located"})
    assert "DISTANCE" in str(caught.value)


def test_locate_refuses_points_digitised_on_another_view(qgis_app, tmp_path):
    """Points in the film CRS of a view turned 20 degrees from the distance raster's: the film CRSs
    name their views apart, and the points are refused, naming both; on the view's own film they pass."""
    import processing
    from qgis.core import QgsCoordinateReferenceSystem, QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    rendered = {}
    for name, azimuth in (("ahead", 0.0), ("turned", 20.0)):
        rendered[name] = processing.run("perspective:render", {
            "DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER), "AZIMUTH": azimuth, "IMAGE_WIDTH": 120,
            "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None,
            "OUTPUT_DISTANCE": str(tmp_path / f"{name}.tif")})["OUTPUT_DISTANCE"]
    points = film_point_layer({"a": (0.0, -2.0)})
    points.setCrs(QgsCoordinateReferenceSystem.fromWkt(gdal.Open(rendered["turned"]).GetProjection()))
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:locate", {"POINTS": points, "DISTANCE": rendered["ahead"], "OUTPUT": "memory:l"})
    assert "POINTS: were digitised on another view (Perspective Relief film, " in str(caught.value)
    assert "az 20.00, 34 mm, eye 1.5 m) than DISTANCE's (Perspective Relief film, " in str(caught.value)
    located = processing.run("perspective:locate", {"POINTS": points, "DISTANCE": rendered["turned"],
                                                    "OUTPUT": "memory:l"})["OUTPUT"]
    assert located.featureCount() == 1


def test_locate_says_when_the_dem_of_the_render_is_gone(qgis_app, tmp_path):
    """The heights of the located points come from the DEM the view was rendered from: gone, the message
    names DISTANCE, the DEM's path and what to do, not a traceback."""
    import processing
    from qgis.core import QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    distance = processing.run("perspective:render", {
        "DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER), "AZIMUTH": 0.0, "IMAGE_WIDTH": 120,
        "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": str(tmp_path / "distance.tif")})["OUTPUT_DISTANCE"]
    dem.unlink()
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:locate", {"POINTS": film_point_layer({"a": (0.0, -2.0)}), "DISTANCE": distance,
                                              "OUTPUT": "memory:l"})
    text = str(caught.value)
    assert text.startswith("DISTANCE: the DEM it was rendered from cannot be read (GDAL cannot open"), text
    assert f"keep the DEM at {dem} or render the view again" in text and "Traceback" not in text, text


def test_locate_refuses_a_render_whose_dem_was_replaced(qgis_app, tmp_path):
    import processing
    from qgis.core import QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    distance = processing.run("perspective:render", {
        "DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER), "AZIMUTH": 0.0, "IMAGE_WIDTH": 120,
        "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": str(tmp_path / "distance.tif")})["OUTPUT_DISTANCE"]
    dataset = gdal.Open(str(dem), gdal.GA_Update)
    band = dataset.GetRasterBand(1)
    band.WriteArray(band.ReadAsArray() + 25.0)  # the terrain raised 25 m, at the same path
    dataset = None
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:locate", {"POINTS": film_point_layer({"a": (0.0, -2.0)}), "DISTANCE": distance,
                                              "OUTPUT": "memory:l"})
    assert str(caught.value).startswith(f"DISTANCE: the DEM at {dem} no longer holds the terrain the view was "
                                        "rendered on: the ground under the observer is "), str(caught.value)


def test_locate_refuses_points_digitised_on_a_view_through_another_lens(qgis_app, tmp_path):
    """The same observer and azimuth through 34 and 100 mm: the film CRSs name the lens, and points on
    the 100 mm view's film are refused with the 34 mm view's distance raster."""
    import processing
    from qgis.core import QgsCoordinateReferenceSystem, QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    rendered = {}
    for focal in (34.0, 100.0):
        rendered[focal] = processing.run("perspective:render", {
            "DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER), "AZIMUTH": 0.0, "IMAGE_WIDTH": 120,
            "FOCAL_LENGTH": focal, "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None,
            "OUTPUT_DISTANCE": str(tmp_path / f"f{focal:g}.tif")})["OUTPUT_DISTANCE"]
    points = film_point_layer({"a": (3.0, -2.0)})
    points.setCrs(QgsCoordinateReferenceSystem.fromWkt(gdal.Open(rendered[100.0]).GetProjection()))
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:locate", {"POINTS": points, "DISTANCE": rendered[34.0], "OUTPUT": "memory:l"})
    assert "POINTS: were digitised on another view (" in str(caught.value) and ", 100 mm, eye 1.5 m)" in str(caught.value)
    located = processing.run("perspective:locate", {"POINTS": points, "DISTANCE": rendered[100.0],
                                                    "OUTPUT": "memory:l"})["OUTPUT"]
    assert located.featureCount() == 1
