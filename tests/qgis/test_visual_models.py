"""The shipped visual-impact models, ``wind_farm_wireline.model3`` and
``terrain_change.model3``, loaded from the laid-out plugin and run with
``processing.run`` on the synthetic ridge of tests/overlay/scene.py.

They were made by ``scripts/make_visual_models.py``; a test regenerates them and
checks that the generator writes the shipped files byte for byte.
"""
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

from tests.overlay import scene
from tests.qgis_env import PLUGIN_DIR, REPO

NAMES = ("wind_farm_wireline.model3", "terrain_change.model3")
REGENERATE = "regenerate them: make plugin && /usr/bin/python3 scripts/make_visual_models.py && make plugin"


def load(name):
    from qgis.core import QgsProcessingModelAlgorithm

    path = PLUGIN_DIR / "perspective_relief" / "models" / name
    assert path.is_file(), f"{path} is missing: run `make plugin`"
    model = QgsProcessingModelAlgorithm()
    assert model.fromFile(str(path))
    return model


def point(x, y):
    return f"{x:.3f},{y:.3f} [EPSG:{scene.EPSG}]"


@pytest.mark.parametrize("name", NAMES)
def test_shipped_models_are_the_source_models(name):
    assert (PLUGIN_DIR / "perspective_relief" / "models" / name).read_bytes() == \
        (REPO / "plugin" / "models" / name).read_bytes()


def test_the_generator_writes_the_shipped_models(tmp_path):
    environment = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    completed = subprocess.run(["/usr/bin/python3", str(REPO / "scripts" / "make_visual_models.py"), str(tmp_path)],
                               capture_output=True, text=True, timeout=300, env=environment, check=False)
    assert completed.returncode == 0, completed.stderr
    for name in NAMES:
        assert (tmp_path / name).read_bytes() == (REPO / "plugin" / "models" / name).read_bytes(), \
            f"{name} is not what the generator writes; {REGENERATE}"


@pytest.mark.parametrize("name", NAMES)
def test_models_validate_and_their_children_resolve(qgis_app, name):
    model = load(name)
    ok, errors = model.validate()
    assert ok, f"{name} no longer validates ({errors}); {REGENERATE}"
    assert all(child.algorithm() is not None for child in model.childAlgorithms().values())


def test_wind_farm_wireline_runs(qgis_app, tmp_path):
    from qgis.core import QgsFeature, QgsGeometry, QgsPointXY, QgsVectorLayer

    import processing

    dem = scene.write(tmp_path / "ridge.tif", scene.ridge_heights())
    turbines = QgsVectorLayer(f"Point?crs=EPSG:{scene.EPSG}&field=name:string&field=hub:double&field=rotor:double",
                              "turbines", "memory")
    features = []
    for number, east in enumerate((-300.0, 0.0, 300.0)):
        feature = QgsFeature(turbines.fields())
        feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(scene.OBSERVER[0] + east, scene.OBSERVER[1] + 4000.0)))
        feature.setAttributes([f"T{number + 1}", 90.0, 120.0])
        features.append(feature)
    turbines.dataProvider().addFeatures(features)
    # The model's outputs are the overlay's: the render's view and distance are steps of its own, which
    # QGIS writes to temporary files.
    outputs = {"overlay:OUTPUT_LINES": tmp_path / "lines.gpkg", "overlay:OUTPUT_POINTS": tmp_path / "points.gpkg",
               "overlay:OUTPUT_IMAGE": tmp_path / "image.tif"}
    results = processing.run(load("wind_farm_wireline.model3"), {
        "DEM": str(dem), "OBSERVER": point(*scene.OBSERVER),
        "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "TURBINES": turbines,
        "HUB_HEIGHT_FIELD": "hub", "ROTOR_DIAMETER_FIELD": "rotor", "LABEL_FIELD": "name",
        "FOCAL_LENGTH": 75.0, "IMAGE_WIDTH": 600, "MAX_DISTANCE": 6000.0,
        **{key: str(path) for key, path in outputs.items()}})
    for key, path in outputs.items():
        assert Path(results[key]).exists(), key
    points = QgsVectorLayer(results["overlay:OUTPUT_POINTS"], "p", "ogr")
    tops = {f["label"]: (f["top_visible"], f["status"]) for f in points.getFeatures()}
    assert tops == {"T1": (True, "in view"), "T2": (True, "in view"), "T3": (True, "in view")}
    lines = QgsVectorLayer(results["overlay:OUTPUT_LINES"], "l", "ogr")
    parts = {(f["part"], bool(f["visible"])) for f in lines.getFeatures()}
    assert ("tower", False) in parts and ("blade", True) in parts
    image = gdal.Open(results["overlay:OUTPUT_IMAGE"])
    assert image.RasterCount == 3 and image.RasterXSize == 600
    assert image.GetMetadata()["FOCAL_LENGTH_MM"] == "75"
    # drawn on the render's view, in its palette's colours, not on the grey drawing of a distance alone
    colours = np.unique(image.ReadAsArray().reshape(3, -1), axis=1).shape[1]
    assert colours > 100, colours
    # Left out, the focal length and the width are the model's own defaults (75 mm, 1600 px), not the
    # render's (34 mm, 1200 px): QGIS hands a child an input left out as NULL.
    defaults = processing.run(load("wind_farm_wireline.model3"), {
        "DEM": str(dem), "OBSERVER": point(*scene.OBSERVER),
        "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "TURBINES": turbines,
        "HUB_HEIGHT_FIELD": "hub", "ROTOR_DIAMETER_FIELD": "rotor", "MAX_DISTANCE": 6000.0,
        **{key: str(path.with_name("default_" + path.name)) for key, path in outputs.items()}})
    view = gdal.Open(defaults["overlay:OUTPUT_IMAGE"])
    assert view.GetMetadata()["FOCAL_LENGTH_MM"] == "75" and view.RasterXSize == 1600
    # The wireline and the tops alone asked for (the overlay's two layers, which it always writes), no image:
    # the render's steps still run.
    alone = processing.run(load("wind_farm_wireline.model3"), {
        "DEM": str(dem), "OBSERVER": point(*scene.OBSERVER),
        "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "TURBINES": turbines,
        "HUB_HEIGHT_FIELD": "hub", "ROTOR_DIAMETER_FIELD": "rotor", "MAX_DISTANCE": 6000.0, "IMAGE_WIDTH": 600,
        "overlay:OUTPUT_LINES": str(tmp_path / "alone_lines.gpkg"), "overlay:OUTPUT_POINTS": str(tmp_path / "alone.gpkg")})
    assert QgsVectorLayer(alone["overlay:OUTPUT_POINTS"], "p", "ogr").featureCount() == 3
    assert alone.get("overlay:OUTPUT_IMAGE") is None


def test_wind_farm_wireline_takes_the_observer_height(qgis_app, tmp_path):
    """OBSERVER_HEIGHT is an input of the wireline model as the render declares it (the same default,
    minimum and maximum), and the height given is the render's: its distance raster, and the image the
    overlay draws on it, record it; left out, the render's default stands."""
    from qgis.core import QgsApplication, QgsFeature, QgsGeometry, QgsPointXY, QgsVectorLayer

    import processing

    model = load("wind_farm_wireline.model3")
    ours = model.parameterDefinition("OBSERVER_HEIGHT")
    render = QgsApplication.processingRegistry().algorithmById("perspective:render").parameterDefinition(
        "OBSERVER_HEIGHT")
    assert ours is not None, f"the model has no OBSERVER_HEIGHT; {REGENERATE}"
    assert (ours.dataType(), ours.defaultValue(), ours.minimum(), ours.maximum()) == \
        (render.dataType(), render.defaultValue(), render.minimum(), render.maximum())
    dem = scene.write(tmp_path / "ridge.tif", scene.ridge_heights())
    turbines = QgsVectorLayer(f"Point?crs=EPSG:{scene.EPSG}&field=hub:double&field=rotor:double", "t", "memory")
    feature = QgsFeature(turbines.fields())
    feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(scene.OBSERVER[0], scene.OBSERVER[1] + 4000.0)))
    feature.setAttributes([90.0, 120.0])
    turbines.dataProvider().addFeatures([feature])
    base = {"DEM": str(dem), "OBSERVER": point(*scene.OBSERVER),
            "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "TURBINES": turbines,
            "HUB_HEIGHT_FIELD": "hub", "ROTOR_DIAMETER_FIELD": "rotor", "IMAGE_WIDTH": 300, "MAX_DISTANCE": 6000.0}
    for height, given in (("12.5", {"OBSERVER_HEIGHT": 12.5}), ("1.5", {})):
        results = processing.run(model, {**base, **given,
                                         "overlay:OUTPUT_LINES": str(tmp_path / f"lines_{height}.gpkg"),
                                         "overlay:OUTPUT_POINTS": str(tmp_path / f"points_{height}.gpkg"),
                                         "overlay:OUTPUT_IMAGE": str(tmp_path / f"image_{height}.tif")})
        distance = gdal.Open(results["CHILD_RESULTS"]["render"]["OUTPUT_DISTANCE"]).GetMetadata()
        assert distance["OBSERVER_HEIGHT"] == height and distance["FILM_CRS"].endswith(f"eye {height} m"), distance
        assert gdal.Open(results["overlay:OUTPUT_IMAGE"]).GetMetadata()["OBSERVER_HEIGHT"] == height


def test_terrain_change_runs(qgis_app, tmp_path):
    import processing

    existing = scene.write(tmp_path / "existing.tif", scene.ridge_heights())
    proposed = scene.write(tmp_path / "proposed.tif", scene.with_mound())
    results = processing.run(load("terrain_change.model3"), {
        "EXISTING_DEM": str(existing), "PROPOSED_DEM": str(proposed), "OBSERVER": point(*scene.OBSERVER),
        "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "IMAGE_WIDTH": 400,
        "MAX_DISTANCE": 6000.0, "TOLERANCE": 1.0,
        "compare:OUTPUT_CHANGE": str(tmp_path / "change.tif"), "compare:OUTPUT_SUMMARY": str(tmp_path / "summary.csv"),
        "existing:OUTPUT_VIEW": str(tmp_path / "existing_view.tif"),
        "proposed:OUTPUT_VIEW": str(tmp_path / "proposed_view.tif")})
    classes = gdal.Open(results["compare:OUTPUT_CHANGE"]).ReadAsArray()
    assert classes.shape == (267, 400) and set(np.unique(classes)) == {0, 1, 3}
    child = results["CHILD_RESULTS"]["compare"]
    assert child["CHANGED_PIXELS"] == int((classes > 0).sum()) and child["SKYLINE_MAX_RISE_DEG"] > 0.3
    summary = Path(results["compare:OUTPUT_SUMMARY"]).read_text().splitlines()
    assert len(summary) == 2
    header, row = summary[0].split(","), summary[1].split(",")
    assert row[header.index("existing_dem")].strip('"') == str(existing)  # the files that stay, not temporary
    assert row[header.index("proposed_dem")].strip('"') == str(proposed)
    # The views' camera, shared: 34 mm and 1.5 m by default; a focal length and eye height given reach both.
    views = [gdal.Open(results[f"{name}:OUTPUT_VIEW"]).GetMetadata() for name in ("existing", "proposed")]
    assert all(v["FOCAL_LENGTH_MM"] == "34" and v["OBSERVER_HEIGHT"] == "1.5" for v in views)
    again = processing.run(load("terrain_change.model3"), {
        "EXISTING_DEM": str(existing), "PROPOSED_DEM": str(proposed), "OBSERVER": point(*scene.OBSERVER),
        "TARGET": point(scene.OBSERVER[0], scene.OBSERVER[1] + 3000.0), "IMAGE_WIDTH": 400,
        "MAX_DISTANCE": 6000.0, "TOLERANCE": 1.0, "FOCAL_LENGTH": 75.0, "OBSERVER_HEIGHT": 10.0,
        "compare:OUTPUT_CHANGE": str(tmp_path / "change75.tif"),
        "existing:OUTPUT_VIEW": str(tmp_path / "existing75.tif"), "proposed:OUTPUT_VIEW": str(tmp_path / "proposed75.tif")})
    views = [gdal.Open(again[f"{name}:OUTPUT_VIEW"]).GetMetadata() for name in ("existing", "proposed")]
    assert all(v["FOCAL_LENGTH_MM"] == "75" and v["OBSERVER_HEIGHT"] == "10" for v in views)
