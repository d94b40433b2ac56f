"""The shipped Processing model ``models/render_with_hillshade.model3``:
``native:hillshade`` chained into ``perspective:render``.

It is loaded from the laid-out plugin (``make plugin`` copies ``plugin/models/``)
and run with ``processing.run`` on the synthetic UTM ridge. The model was made by
``scripts/make_model.py``; the last test fails when the render algorithm's
parameters have moved on since, and says how to regenerate the model.
"""
from pathlib import Path

import numpy as np
import pytest
from osgeo import gdal

from tests.qgis import terrain
from tests.qgis_env import PLUGIN_DIR, REPO

MODEL = PLUGIN_DIR / "perspective_relief" / "models" / "render_with_hillshade.model3"
SOURCE = REPO / "plugin" / "models" / "render_with_hillshade.model3"
OUTPUTS = ("render:OUTPUT_VIEW", "render:OUTPUT_DISTANCE", "render:OUTPUT_CLASSES")
INPUTS = {"DEM", "OBSERVER", "TARGET", "IMAGE_WIDTH", "MAX_DISTANCE", "Z_FACTOR", "LIGHT_AZIMUTH", "LIGHT_ALTITUDE"}
REGENERATE = "regenerate it: make plugin && /usr/bin/python3 scripts/make_model.py && make plugin"


@pytest.fixture
def model(qgis_app):
    from qgis.core import QgsProcessingModelAlgorithm

    assert MODEL.is_file(), f"{MODEL} is missing: run `make plugin`"
    loaded = QgsProcessingModelAlgorithm()
    assert loaded.fromFile(str(MODEL))
    return loaded


@pytest.fixture(scope="module")
def ridge(tmp_path_factory):
    return terrain.ridge_dem(tmp_path_factory.mktemp("model_ridge") / "ridge_utm35.tif")


def test_shipped_model_is_the_source_model():
    assert MODEL.read_bytes() == SOURCE.read_bytes()


def test_model_inputs_outputs_and_children(model):
    names = {p.name() for p in model.parameterDefinitions()}
    assert names == INPUTS | set(OUTPUTS)
    children = model.childAlgorithms()
    assert {c.algorithmId() for c in children.values()} == {"native:hillshade", "perspective:render"}
    # the provider held by the qgis_app fixture lets the child resolve
    assert all(c.algorithm() is not None for c in children.values())
    render = children["render"]
    hillshade_source = render.parameterSources()["HILLSHADE"][0]
    assert (hillshade_source.outputChildId(), hillshade_source.outputName()) == ("hillshade", "OUTPUT")
    assert render.parameterSources()["DEM"][0].parameterName() == "DEM"
    assert children["hillshade"].parameterSources()["INPUT"][0].parameterName() == "DEM"
    assert "geographic" in model.shortHelpString() and "Z factor" in model.shortHelpString()


def test_model_validates_against_the_current_render(model):
    """Every fixed value the model gives the render is still a parameter, with its current default."""
    ok, errors = model.validate()
    assert ok, f"the model no longer validates ({errors}); {REGENERATE}"
    from qgis.core import QgsProcessingModelChildParameterSource

    render = model.childAlgorithm("render")
    algorithm = render.algorithm()
    for key, sources in render.parameterSources().items():
        definition = algorithm.parameterDefinition(key)
        assert definition is not None, f"the model sets {key}, which perspective:render no longer has; {REGENERATE}"
        if sources[0].source() == QgsProcessingModelChildParameterSource.StaticValue:
            assert sources[0].staticValue() == definition.defaultValue(), \
                f"the model fixes {key} = {sources[0].staticValue()!r}, the default is now " \
                f"{definition.defaultValue()!r}; {REGENERATE}"


def test_model_runs_on_a_projected_dem(model, ridge, tmp_path):
    import processing

    destinations = {key: str(tmp_path / (key.split("_", 1)[1].lower() + ".tif")) for key in OUTPUTS}
    results = processing.run(model, {
        "DEM": str(ridge),
        "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
        "TARGET": terrain.lonlat_arg(terrain.TARGET),
        "IMAGE_WIDTH": 300,
        "MAX_DISTANCE": 15000.0,
        "Z_FACTOR": 1.0,
        "LIGHT_AZIMUTH": 135.0,
        "LIGHT_ALTITUDE": 45.0,
        **destinations,
    })
    for key in OUTPUTS:
        assert results[key] == destinations[key]
        dataset = gdal.Open(destinations[key])
        assert (dataset.RasterXSize, dataset.RasterYSize) == (300, 200), key
    view = gdal.Open(destinations["render:OUTPUT_VIEW"])
    hillshade = view.GetMetadata()["HILLSHADE"]
    assert not hillshade.startswith("computed") and Path(hillshade).suffix == ".tif"
    assert results["CHILD_RESULTS"]["hillshade"]["OUTPUT"] == hillshade
    classes = gdal.Open(destinations["render:OUTPUT_CLASSES"]).ReadAsArray()
    shade = view.ReadAsArray()[classes > 0] // 16
    # the plain at 45 degrees takes one class; the slopes facing the south-east light others
    assert len(np.unique(shade)) >= 3 and shade.min() >= 1 and shade.max() <= 15


def test_model_on_a_geographic_dem_with_the_documented_z_factor(model, jacksboro_tif, tmp_path):
    """The help's Z factor for a degrees DEM, 1 / (111320 cos(latitude)), gives a graded hillshade;
    1 sends the slopes facing away from the light to the darkest class."""
    import math

    import processing
    from perspective_relief.sample_data import OBSERVER_LONLAT, TARGET_LONLAT

    shades = {}
    for name, z_factor in (("documented", 1.0 / (111320.0 * math.cos(math.radians(OBSERVER_LONLAT[1])))),
                           ("one", 1.0)):
        view = tmp_path / f"view_{name}.tif"
        classes = tmp_path / f"classes_{name}.tif"
        processing.run(model, {
            "DEM": str(jacksboro_tif),
            "OBSERVER": terrain.point_arg(*OBSERVER_LONLAT, 4326),
            "TARGET": terrain.point_arg(*TARGET_LONLAT, 4326),
            "IMAGE_WIDTH": 300, "MAX_DISTANCE": 15000.0, "Z_FACTOR": z_factor,
            "LIGHT_AZIMUTH": 315.0, "LIGHT_ALTITUDE": 45.0,
            "render:OUTPUT_VIEW": str(view), "render:OUTPUT_CLASSES": str(classes), "render:OUTPUT_DISTANCE": None,
        })
        ground = gdal.Open(str(classes)).ReadAsArray() > 0
        shades[name] = gdal.Open(str(view)).ReadAsArray()[ground] // 16
    assert len(np.unique(shades["documented"])) >= 8
    assert (shades["documented"] == 1).mean() < 0.01
    assert (shades["one"] == 1).mean() > 0.1  # the darkest class: slopes away from the light gone black
