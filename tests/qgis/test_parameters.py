"""Each numeric parameter is defined once (perspective_relief.limits.PARAMETERS), and the
Processing algorithm, the Python API and the shipped models agree with that table: the
same type, default, range and words, and the same verdict on the same value."""
import inspect

import pytest

import perspective_relief as pr
from perspective_relief import api, limits
from tests.qgis import terrain


@pytest.fixture(scope="module")
def algorithm(qgis_app):
    from qgis.core import QgsApplication

    return QgsApplication.processingRegistry().algorithmById("perspective:render")


@pytest.fixture(scope="module")
def ridge(tmp_path_factory):
    return str(terrain.ridge_dem(tmp_path_factory.mktemp("parameters") / "ridge.tif"))


@pytest.mark.parametrize("key", sorted(limits.PARAMETERS))
def test_the_algorithm_declares_each_number_as_the_table_defines_it(algorithm, key):
    from qgis.core import QgsProcessingParameterDefinition, QgsProcessingParameterNumber

    p = limits.PARAMETERS[key]
    definition = algorithm.parameterDefinition(key)
    assert isinstance(definition, QgsProcessingParameterNumber)
    expected_type = QgsProcessingParameterNumber.Integer if p.type is int else QgsProcessingParameterNumber.Double
    assert definition.dataType() == expected_type
    assert (definition.minimum(), definition.maximum()) == (p.minimum, p.maximum)
    assert definition.description() == p.help
    assert definition.defaultValue() == limits.default(key, api.SAMPLING_DEFAULTS)
    assert bool(definition.flags() & QgsProcessingParameterDefinition.FlagOptional) == p.optional
    assert bool(definition.flags() & QgsProcessingParameterDefinition.FlagAdvanced) == p.advanced


def test_the_api_defaults_are_the_table_defaults():
    signature = inspect.signature(api.render)
    for key, p in limits.PARAMETERS.items():
        if p.sampling_option:
            continue  # the core's defaults, through sampling=None
        assert signature.parameters[key.lower()].default == p.default, key


@pytest.mark.parametrize("key, inside, outside", [
    ("MAX_DISTANCE", 0.5, 0.05), ("MAX_DISTANCE", 5e6, 2e7), ("OBSERVER_HEIGHT", 0.0, -0.5),
    ("FOCAL_LENGTH", 2.0, 0.05), ("REFRACTION", -0.5, 1.0), ("HORIZONTAL_FOV", 0.2, 0.05),
    ("AZIMUTH", -359.0, 400.0), ("LIGHT_AZIMUTH", 359.0, -361.0), ("LIGHT_ALTITUDE", 90.0, 95.0),
])
def test_the_api_and_the_algorithm_give_the_same_verdict(algorithm, ridge, tmp_path, key, inside, outside):
    from qgis.core import QgsProcessingContext

    base = {"DEM": ridge, "OBSERVER": terrain.point_arg(*terrain.OBSERVER, terrain.EPSG), "AZIMUTH": 0.0,
            "IMAGE_WIDTH": 60, "OUTPUT_VIEW": str(tmp_path / "view.tif")}
    keywords = dict(azimuth=0.0, image_width=60, outputs=("classes",))
    if key == "HORIZONTAL_FOV":
        base["PROJECTION"] = 1
        keywords["projection"] = "cylindrical"
    context = QgsProcessingContext()
    ok, message = algorithm.checkParameterValues({**base, key: inside}, context)
    assert ok, message
    pr.render(ridge, terrain.OBSERVER, **{**keywords, key.lower(): inside})  # no error

    ok, message = algorithm.checkParameterValues({**base, key: outside}, context)
    assert not ok
    with pytest.raises(pr.ParameterError) as caught:
        pr.render(ridge, terrain.OBSERVER, **{**keywords, key.lower(): outside})
    assert str(caught.value) == message == f"{key}: {limits.out_of_range(key, outside)}"


def test_the_models_inputs_take_the_tables_ranges(qgis_app):
    from qgis.core import QgsApplication

    registry = QgsApplication.processingRegistry()
    checked = 0
    for model_id in ("perspective:render_with_hillshade", "perspective:wind_farm_wireline",
                     "perspective:terrain_change"):
        model = registry.algorithmById(model_id)
        assert model is not None, model_id
        for definition in model.parameterDefinitions():
            # The inputs the models pass to perspective:render (render_with_hillshade's light is the hillshade's).
            if definition.name() not in ("AZIMUTH", "OBSERVER_HEIGHT", "FOCAL_LENGTH", "IMAGE_WIDTH", "MAX_DISTANCE"):
                continue
            p = limits.PARAMETERS[definition.name()]
            assert (definition.minimum(), definition.maximum()) == (p.minimum, p.maximum), (model_id, p.key)
            checked += 1
    assert checked == 5 + 4 + 4  # render_with_hillshade, wind_farm_wireline, terrain_change
