"""``perspective:demmaxima`` and perspective:render's DEM_MAXIMA through ``processing.run`` in a headless
QGIS, and end to end through ``qgis_process``: the walled terrain of tests/core/test_culling.py, whose
far side the near wall hides."""
import json

import numpy as np
import pytest
from osgeo import gdal

from tests.core import test_culling as walled
from tests.qgis.feedback import recording_feedback
from tests.qgis_env import run_qgis_process

TIMEOUT = 180


def _render_parameters(dem, folder, stem, **extra):
    x, y = walled.OBSERVER
    return dict({"DEM": dem, "OBSERVER": f"{x},{y} [EPSG:{walled.EPSG}]", "AZIMUTH": 0.0, "MAX_DISTANCE": 25000.0,
                 "IMAGE_WIDTH": 600, "OBSERVER_HEIGHT": 2.0, "OUTPUT_VIEW": str(folder / f"{stem}_view.tif"),
                 "OUTPUT_DISTANCE": str(folder / f"{stem}_distance.tif"),
                 "OUTPUT_CLASSES": str(folder / f"{stem}_classes.tif")}, **extra)


def _same_rasters(a, b):
    for key in ("OUTPUT_VIEW", "OUTPUT_DISTANCE", "OUTPUT_CLASSES"):
        x, y = gdal.Open(a[key]).ReadAsArray(), gdal.Open(b[key]).ReadAsArray()
        assert np.array_equal(x, y, equal_nan=True), key


@pytest.fixture(scope="module")
def walled_dem(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walled_processing")
    return folder, walled._dem(folder)


def test_demmaxima_and_dem_maxima_through_processing_run(qgis_app, walled_dem):
    import processing

    folder, dem = walled_dem
    feedback = recording_feedback()
    built = processing.run("perspective:demmaxima", {"DEM": dem, "OUTPUT": str(folder / "dem_maxima.tif")},
                           feedback=feedback)
    assert built["OUTPUT"] == str(folder / "dem_maxima.tif")
    assert any("Wrote the maxima of 3,000 x 3,000 cells" in line for line in feedback.infos), feedback.infos
    full = processing.run("perspective:render", _render_parameters(dem, folder, "full"))
    feedback = recording_feedback()
    culled = processing.run("perspective:render", _render_parameters(dem, folder, "culled",
                                                                     DEM_MAXIMA=built["OUTPUT"]), feedback=feedback)
    _same_rasters(culled, full)
    assert any("DEM_MAXIMA: " in line and "proved hidden" in line for line in feedback.infos), feedback.infos


def test_maxima_of_another_dem_are_refused_naming_dem_maxima(qgis_app, walled_dem, tmp_path):
    import processing
    from qgis.core import QgsProcessingException

    folder, dem = walled_dem
    feedback = recording_feedback()
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:render", _render_parameters(dem, tmp_path, "bad", DEM_MAXIMA=dem), feedback=feedback)
    text = "\n".join([str(caught.value), *feedback.errors])
    assert "DEM_MAXIMA: " in text and "is the DEM itself, not its maxima" in text and "perspective:demmaxima" in text
    assert not list(tmp_path.iterdir())  # nothing written
    feedback = recording_feedback()
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:render", _render_parameters(dem, tmp_path, "gone",
                                                                DEM_MAXIMA=str(tmp_path / "gone.tif")), feedback=feedback)
    text = "\n".join([str(caught.value), *feedback.errors])
    assert "DEM_MAXIMA: " in text and "is no file; check the path" in text, text


def test_demmaxima_and_dem_maxima_through_qgis_process(walled_dem, tmp_path):
    folder, dem = walled_dem
    built = run_qgis_process(["--json", "run", "perspective:demmaxima", "--", f"DEM={dem}",
                              f"OUTPUT={tmp_path / 'maxima.tif'}"], timeout=TIMEOUT)
    assert built.returncode == 0, built.stderr
    maxima = json.loads(built.stdout)["results"]["OUTPUT"]
    arguments = [f"{key}={value}" for key, value in
                 _render_parameters(dem, tmp_path, "cli", DEM_MAXIMA=maxima).items()]
    rendered = run_qgis_process(["--json", "run", "perspective:render", "--", *arguments], timeout=TIMEOUT)
    assert rendered.returncode == 0, rendered.stderr
    results = json.loads(rendered.stdout)["results"]
    full = run_qgis_process(["--json", "run", "perspective:render", "--",
                             *[f"{key}={value}" for key, value in _render_parameters(dem, tmp_path, "plain").items()]],
                            timeout=TIMEOUT)
    assert full.returncode == 0, full.stderr
    _same_rasters(results, json.loads(full.stdout)["results"])
    refused = run_qgis_process(["run", "perspective:demmaxima", "--", f"DEM={dem}", f"OUTPUT={dem}"], timeout=TIMEOUT)
    assert refused.returncode != 0
    assert "OUTPUT: " in refused.stderr + refused.stdout and "Traceback" not in refused.stderr, refused.stderr


def test_render_many_takes_dem_maxima_for_every_view(qgis_app, walled_dem, tmp_path):
    import processing

    from tests.qgis.test_render_many_processing import point_layer

    folder, dem = walled_dem
    maxima = processing.run("perspective:demmaxima", {"DEM": dem, "OUTPUT": str(tmp_path / "maxima.tif")})["OUTPUT"]
    x, y = walled.OBSERVER
    layer = point_layer(tmp_path / "points.gpkg", [("a", (x, y), 2.0, 0.0, None), ("b", (x + 800.0, y), 2.0, 10.0, None)])
    common = {"DEM": dem, "VIEWPOINTS": layer, "NAME_FIELD": "label", "HEIGHT_FIELD": "eye",
              "AZIMUTH_FIELD": "bearing", "IMAGE_WIDTH": 600, "MAX_DISTANCE": 25000.0, "VISIBLE_AREA": False}
    for name, extra in (("full", {}), ("culled", {"DEM_MAXIMA": maxima})):
        processing.run("perspective:render_many", {**common, **extra, "OUTPUT_FOLDER": str(tmp_path / name)})
    for view in ("a", "b"):
        for kind in ("view", "distance", "classes"):
            culled = gdal.Open(str(tmp_path / "culled" / f"{view}_{kind}.tif"))
            full = gdal.Open(str(tmp_path / "full" / f"{view}_{kind}.tif"))
            assert culled.GetRasterBand(1).ReadAsArray().tobytes() == full.GetRasterBand(1).ReadAsArray().tobytes()
        assert "proved hidden" in culled.GetMetadataItem("DEM_READ"), culled.GetMetadataItem("DEM_READ")


def test_render_many_refuses_maxima_of_another_dem_before_any_view(walled_dem, tmp_path):
    from perspective_relief import api, batch

    folder, dem = walled_dem
    x, y = walled.OBSERVER
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .* is the DEM itself, not its maxima"):
        batch.render_many(dem, [{"x": x, "y": y, "name": "a"}], folder=str(tmp_path / "views"), azimuth=0.0,
                          dem_maxima=dem)
    assert not (tmp_path / "views").exists()
