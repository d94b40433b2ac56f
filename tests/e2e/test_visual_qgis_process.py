"""``perspective:overlay`` and ``perspective:compare`` through ``qgis_process`` (the wrapper in
scripts/), on the synthetic ridge of tests/overlay/scene.py rendered with the API."""
import json

import numpy as np
import pytest

from tests.overlay import scene
from tests.qgis_env import run_qgis_process
from tests.rasters import write_geotiff

TIMEOUT = 300


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    folder = tmp_path_factory.mktemp("visual_qgis_process")
    dem = scene.write(folder / "ridge.tif", scene.ridge_heights())
    distance, view = scene.render(dem, folder, "ridge", image_width=400)
    mound = scene.write(folder / "mound.tif", scene.with_mound())
    mound_distance, _ = scene.render(mound, folder, "mound", image_width=400)
    turbines = write_turbines(folder / "turbines.gpkg", [("T1", scene.OBSERVER[0] - 500, scene.OBSERVER[1] + 4000)])
    return {"distance": distance, "view": view, "mound": mound_distance, "turbines": turbines, "folder": folder}


def write_turbines(path, turbines):
    """A GeoPackage of turbine points (name, hub 90 m, rotor 120 m) in UTM 35N, written with OGR."""
    from osgeo import ogr, osr

    srs = osr.SpatialReference()
    srs.ImportFromEPSG(scene.EPSG)
    dataset = ogr.GetDriverByName("GPKG").CreateDataSource(str(path))
    layer = dataset.CreateLayer("turbines", srs, ogr.wkbPoint)
    for name, kind in (("name", ogr.OFTString), ("hub", ogr.OFTReal), ("rotor", ogr.OFTReal)):
        layer.CreateField(ogr.FieldDefn(name, kind))
    for name, x, y in turbines:
        feature = ogr.Feature(layer.GetLayerDefn())
        feature.SetField("name", name)
        feature.SetField("hub", 90.0)
        feature.SetField("rotor", 120.0)
        feature.SetGeometry(ogr.CreateGeometryFromWkt(f"POINT ({x} {y})"))
        layer.CreateFeature(feature)
        feature = None
    layer = dataset = None
    return path


def features_uri(path):
    return str(path)


def test_overlay_runs(rendered, tmp_path):
    result = run_qgis_process([
        "--json", "run", "perspective:overlay", "--", f"DISTANCE={rendered['distance']}",
        f"VIEW={rendered['view']}", f"FEATURES={features_uri(rendered['turbines'])}", "KIND=1",
        "HUB_HEIGHT_FIELD=hub", "ROTOR_DIAMETER_FIELD=rotor", "LABEL_FIELD=name",
        f"OUTPUT_LINES={tmp_path / 'lines.gpkg'}", f"OUTPUT_POINTS={tmp_path / 'points.gpkg'}",
        f"OUTPUT_IMAGE={tmp_path / 'image.tif'}"], timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr + result.stdout
    results = json.loads(result.stdout)["results"]
    assert results["IN_VIEW"] == 1 and (tmp_path / "image.tif").is_file() and (tmp_path / "lines.gpkg").is_file()


def test_compare_runs(rendered, tmp_path):
    result = run_qgis_process([
        "--json", "run", "perspective:compare", "--", f"EXISTING={rendered['distance']}",
        f"PROPOSED={rendered['mound']}", "TOLERANCE=1", f"OUTPUT_CHANGE={tmp_path / 'change.tif'}"], timeout=TIMEOUT)
    assert result.returncode == 0, result.stderr + result.stdout
    results = json.loads(result.stdout)["results"]
    assert results["CHANGED_PIXELS"] > 0 and results["CLASS_3_PIXELS"] > 0


def test_a_raster_without_camera_fails_naming_the_parameter(rendered, tmp_path):
    plain = write_geotiff(tmp_path / "plain.tif", np.zeros((40, 60), np.float32), (0, 1, 0, 40, 0, -1), 32635)
    result = run_qgis_process([
        "run", "perspective:overlay", "--", f"DISTANCE={plain}", f"FEATURES={features_uri(rendered['turbines'])}",
        f"OUTPUT_LINES={tmp_path / 'lines.gpkg'}", f"OUTPUT_POINTS={tmp_path / 'points.gpkg'}"], timeout=TIMEOUT)
    assert result.returncode != 0
    assert "DISTANCE: " in result.stdout + result.stderr and "has no camera metadata" in result.stdout + result.stderr
    result = run_qgis_process([
        "run", "perspective:compare", "--", f"EXISTING={rendered['distance']}", f"PROPOSED={plain}",
        f"OUTPUT_CHANGE={tmp_path / 'change.tif'}"], timeout=TIMEOUT)
    assert result.returncode != 0 and "PROPOSED: " in result.stdout + result.stderr
    assert not (tmp_path / "change.tif").exists()


def test_overlay_refuses_to_write_its_lines_over_the_features(rendered, tmp_path):
    turbines = write_turbines(tmp_path / "turbines.gpkg", [("T1", scene.OBSERVER[0] - 500, scene.OBSERVER[1] + 4000)])
    before = turbines.read_bytes()
    process = run_qgis_process(["run", "perspective:overlay", "--", f"DISTANCE={rendered['distance']}",
                                f"FEATURES={turbines}", "KIND=1", "HUB_HEIGHT_FIELD=hub", "ROTOR_DIAMETER_FIELD=rotor",
                                f"OUTPUT_LINES={turbines}", f"OUTPUT_POINTS={tmp_path / 'points.gpkg'}"],
                               timeout=TIMEOUT)
    text = process.stdout + process.stderr
    assert process.returncode != 0, text[-2000:]
    assert f"OUTPUT_LINES: {turbines} is the file of FEATURES, an input of this run" in text, text[-2000:]
    assert "Traceback" not in text and turbines.read_bytes() == before
