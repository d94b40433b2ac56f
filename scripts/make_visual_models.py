"""Generate the visual-impact Processing models in ``plugin/models/``:

* ``wind_farm_wireline.model3``: a DEM, an observer, a target and a layer of
  turbine points, through ``perspective:render`` and ``perspective:overlay``
  (KIND turbine): the printed image (the view with the wireline drawn in),
  the wireline and the turbines' tops; the view and its distance raster are
  the model's own temporary files.
* ``terrain_change.model3``: an existing and a proposed DEM, through two
  ``perspective:render`` runs with the same camera and ``perspective:compare``:
  the change raster, the summary table and both views.

Run after ``make plugin`` (the children are resolved from the laid-out plugin)::

    /usr/bin/python3 scripts/make_visual_models.py [FOLDER]

then ``make plugin`` again, which copies ``plugin/models/`` into the plugin.
The output is the same byte for byte from run to run: every component has a
fixed id, position and description, and Qt's hash seed is fixed.
"""
import importlib.util
import os
import sys
from pathlib import Path

# Qt orders an XML element's attributes by a hash seeded at random per process; a fixed seed,
# set before Qt loads, makes the written models the same from run to run.
os.environ["QT_HASH_SEED"] = "0"

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from scripts import qgis_env  # noqa: E402 - the repository root must be on sys.path first

_spec = importlib.util.spec_from_file_location("make_model", REPO / "scripts" / "make_model.py")
make_model = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_model)

DEFAULT_FOLDER = REPO / "plugin" / "models"
GROUP = "Perspective Relief"

WIND_FARM_HELP = {
    "ALG_DESC": (
        "Renders the view from an observer toward a target (perspective:render) and draws a layout of wind "
        "turbines into it as a wireline (perspective:overlay, KIND turbine): each turbine's tower from the "
        "ground to the hub and its rotor facing the observer, a circle and three blades, one up; solid where "
        "the rendered terrain leaves it visible, dashed where it hides it. A Type 2 visualisation (wireline) "
        "in the terms of the Landscape Institute's TGN 06/19."
    ),
    "ALG_CREATOR": "Perspective Relief",
    "ALG_HELP_CREATOR": "Perspective Relief",
    "ALG_VERSION": "1",
    "SHORT_DESCRIPTION": "Perspective view, then the turbines drawn into it with what the terrain hides.",
    "DEM": "DEM, heights in metres, in any CRS.",
    "OBSERVER": "Where the camera stands; any CRS.",
    "TARGET": "The point the camera looks toward (the centre of the image); any CRS.",
    "TURBINES": "The turbine layout: one point a turbine, in any CRS.",
    "HUB_HEIGHT_FIELD": "Field of TURBINES with the hub height above the ground, metres.",
    "ROTOR_DIAMETER_FIELD": "Field of TURBINES with the rotor diameter, metres.",
    "LABEL_FIELD": "Field of TURBINES to label the turbines with (optional).",
    "FOCAL_LENGTH": "Focal length on 36 x 24 mm film: 75 mm (about 27 degrees across) for NatureScot's single frames.",
    "IMAGE_WIDTH": "Width of the view in pixels.",
    "MAX_DISTANCE": "Reach of the view, metres.",
    "OBSERVER_HEIGHT": "Eye above the ground, metres.",
    "overlay:OUTPUT_LINES": "The wireline in film millimetres: visible solid, hidden dashed.",
    "overlay:OUTPUT_POINTS": "One point per turbine at its blade tip, with its visibility.",
    "overlay:OUTPUT_IMAGE": "The view with the wireline drawn in, RGB GeoTIFF.",
}

TERRAIN_CHANGE_HELP = {
    "ALG_DESC": (
        "Renders the view of an existing and of a proposed terrain from the same observer toward the same "
        "target with the same camera (perspective:render, twice), and compares the two distance rasters "
        "(perspective:compare): where new terrain stands in front (a mound, a spoil heap), where terrain "
        "removed shows farther ground (a cut), where sky is hidden and where terrain opens to the sky, with a "
        "summary of the changed share, solid angle and skyline. The two DEMs must agree under the observer, "
        "so that the eye stands at the same height in both."
    ),
    "ALG_CREATOR": "Perspective Relief",
    "ALG_HELP_CREATOR": "Perspective Relief",
    "ALG_VERSION": "1",
    "SHORT_DESCRIPTION": "Two perspective views, existing and proposed terrain, compared.",
    "EXISTING_DEM": "DEM of the terrain as it is, heights in metres.",
    "PROPOSED_DEM": "DEM of the terrain as proposed (the same terrain with the mound, the cut...).",
    "OBSERVER": "Where the camera stands; any CRS.",
    "TARGET": "The point the camera looks toward; any CRS.",
    "IMAGE_WIDTH": "Width of the views in pixels.",
    "MAX_DISTANCE": "Reach of the views, metres.",
    "FOCAL_LENGTH": "Focal length of both views, millimetres on 36 x 24 mm film (34 mm by default).",
    "OBSERVER_HEIGHT": "Eye above the ground of both views, metres.",
    "TOLERANCE": "Distances that differ by more than this (metres, or 0.1 % of the distance) count as changed.",
    "compare:OUTPUT_CHANGE": "Change class per pixel: 0 unchanged, 1 new terrain in front, 2 terrain removed, "
                             "3 sky now hidden, 4 terrain now open to the sky.",
    "compare:OUTPUT_SUMMARY": "The summary as a one-row table.",
    "existing:OUTPUT_VIEW": "The view of the existing terrain.",
    "proposed:OUTPUT_VIEW": "The view of the proposed terrain.",
}


def _outputs(child, names, x, y):
    from qgis.core import QgsProcessingModelOutput
    from qgis.PyQt.QtCore import QPointF

    outputs = {}
    for index, (name, description) in enumerate(names.items()):
        output = QgsProcessingModelOutput(name, description)
        output.setChildId(child.childId())
        output.setChildOutputName(name)
        output.setMandatory(False)
        output.setPosition(QPointF(x, y + 60 * index))
        outputs[name] = output
    child.setModelOutputs(outputs)


def _model(name, help_content):
    from qgis.core import QgsProcessingModelAlgorithm, QgsProcessingModelParameter
    from qgis.PyQt.QtCore import QPointF

    model = QgsProcessingModelAlgorithm(name, GROUP)
    model.setName(name)
    model.setGroup(GROUP)

    def add_input(definition, x, y):
        component = QgsProcessingModelParameter(definition.name())
        component.setDescription(definition.description())
        component.setPosition(QPointF(x, y))
        model.addModelParameter(definition, component)

    return model, add_input


def _child(algorithm_id, child_id, description, x, y):
    from qgis.core import QgsProcessingModelChildAlgorithm
    from qgis.PyQt.QtCore import QPointF

    child = QgsProcessingModelChildAlgorithm(algorithm_id)
    child.setChildId(child_id)
    child.setDescription(description)
    child.setPosition(QPointF(x, y))
    return child


def build_wind_farm():
    from qgis.core import QgsProcessing
    from qgis.core import QgsProcessingModelChildParameterSource as Source
    from qgis.core import (QgsProcessingParameterFeatureSource, QgsProcessingParameterField,
                           QgsProcessingParameterNumber, QgsProcessingParameterPoint,
                           QgsProcessingParameterRasterLayer)

    from perspective_relief.algorithms.render import number_parameter

    model, add_input = _model("wind_farm_wireline", WIND_FARM_HELP)
    double = QgsProcessingParameterNumber.Double
    add_input(QgsProcessingParameterRasterLayer("DEM", "DEM (heights in metres)"), 120, 60)
    add_input(QgsProcessingParameterPoint("OBSERVER", "Observer"), 320, 60)
    add_input(QgsProcessingParameterPoint("TARGET", "Target (the camera looks toward it)"), 520, 60)
    add_input(QgsProcessingParameterFeatureSource("TURBINES", "Turbines (points)",
                                                  [QgsProcessing.TypeVectorPoint]), 720, 60)
    add_input(QgsProcessingParameterField("HUB_HEIGHT_FIELD", "Hub height field (m)", None, "TURBINES",
                                          QgsProcessingParameterField.Numeric), 720, 140)
    add_input(QgsProcessingParameterField("ROTOR_DIAMETER_FIELD", "Rotor diameter field (m)", None, "TURBINES",
                                          QgsProcessingParameterField.Numeric), 720, 220)
    add_input(QgsProcessingParameterField("LABEL_FIELD", "Label field", None, "TURBINES",
                                          QgsProcessingParameterField.Any, optional=True), 720, 300)
    # The render's inputs with the ranges of its parameter table (perspective_relief.limits).
    add_input(number_parameter("FOCAL_LENGTH", default=75.0, description="Focal length (mm, on 36 x 24 mm film)"),
              120, 140)
    add_input(number_parameter("IMAGE_WIDTH", default=1600), 320, 140)
    add_input(number_parameter("MAX_DISTANCE"), 520, 140)
    add_input(number_parameter("OBSERVER_HEIGHT"), 120, 220)

    render = _child("perspective:render", "render", "Render perspective view", 320, 420)
    for key in ("DEM", "OBSERVER", "TARGET", "MAX_DISTANCE", "OBSERVER_HEIGHT"):
        render.addParameterSources(key, [Source.fromModelParameter(key)])
    for key, default in (("FOCAL_LENGTH", 75.0), ("IMAGE_WIDTH", 1600)):  # not the render's own defaults
        render.addParameterSources(key, [make_model.model_input(key, default)])
    make_model._static_defaults(render)
    # The view and the distance are steps of the model's own (temporary files), so that a run that names
    # only the overlay's outputs still renders both, and the image holds the view's colours.
    model.addChildAlgorithm(render)

    overlay = _child("perspective:overlay", "overlay", "Overlay the turbines on the view", 620, 520)
    overlay.addParameterSources("DISTANCE", [Source.fromChildOutput("render", "OUTPUT_DISTANCE")])
    overlay.addParameterSources("VIEW", [Source.fromChildOutput("render", "OUTPUT_VIEW")])
    overlay.addParameterSources("FEATURES", [Source.fromModelParameter("TURBINES")])
    overlay.addParameterSources("KIND", [Source.fromStaticValue(1)])
    for key in ("HUB_HEIGHT_FIELD", "ROTOR_DIAMETER_FIELD", "LABEL_FIELD"):
        overlay.addParameterSources(key, [Source.fromModelParameter(key)])
    make_model._static_defaults(overlay)
    _outputs(overlay, {"OUTPUT_LINES": "Wireline (film mm)", "OUTPUT_POINTS": "Turbine tops (film mm)",
                       "OUTPUT_IMAGE": "View with the wireline"}, 860, 480)
    model.addChildAlgorithm(overlay)
    model.updateDestinationParameters()
    model.setHelpContent(WIND_FARM_HELP)
    return model


def build_terrain_change():
    from qgis.core import QgsProcessingModelChildParameterSource as Source
    from qgis.core import QgsProcessingParameterNumber, QgsProcessingParameterPoint, QgsProcessingParameterRasterLayer

    from perspective_relief.algorithms.render import number_parameter

    model, add_input = _model("terrain_change", TERRAIN_CHANGE_HELP)
    double = QgsProcessingParameterNumber.Double
    add_input(QgsProcessingParameterRasterLayer("EXISTING_DEM", "DEM of the existing terrain"), 120, 60)
    add_input(QgsProcessingParameterRasterLayer("PROPOSED_DEM", "DEM of the proposed terrain"), 320, 60)
    add_input(QgsProcessingParameterPoint("OBSERVER", "Observer"), 520, 60)
    add_input(QgsProcessingParameterPoint("TARGET", "Target (the camera looks toward it)"), 720, 60)
    add_input(number_parameter("IMAGE_WIDTH"), 120, 140)
    add_input(number_parameter("MAX_DISTANCE"), 320, 140)
    add_input(QgsProcessingParameterNumber("TOLERANCE", "Tolerance (m)", double, 1.0, False, 0.0, 1000000.0),
              520, 140)
    add_input(number_parameter("FOCAL_LENGTH"), 720, 140)
    add_input(number_parameter("OBSERVER_HEIGHT"), 920, 140)
    for number, (child_id, dem) in enumerate((("existing", "EXISTING_DEM"), ("proposed", "PROPOSED_DEM"))):
        render = _child("perspective:render", child_id, f"Render the {child_id} terrain", 220 + 300 * number, 380)
        render.addParameterSources("DEM", [Source.fromModelParameter(dem)])
        for key in ("OBSERVER", "TARGET", "IMAGE_WIDTH", "MAX_DISTANCE", "FOCAL_LENGTH", "OBSERVER_HEIGHT"):
            render.addParameterSources(key, [Source.fromModelParameter(key)])
        make_model._static_defaults(render)
        _outputs(render, {"OUTPUT_VIEW": f"View of the {child_id} terrain"}, 120 + 300 * number, 500)
        model.addChildAlgorithm(render)
    compare = _child("perspective:compare", "compare", "Compare the views", 420, 600)
    compare.addParameterSources("EXISTING", [Source.fromChildOutput("existing", "OUTPUT_DISTANCE")])
    compare.addParameterSources("PROPOSED", [Source.fromChildOutput("proposed", "OUTPUT_DISTANCE")])
    compare.addParameterSources("TOLERANCE", [Source.fromModelParameter("TOLERANCE")])
    make_model._static_defaults(compare)
    _outputs(compare, {"OUTPUT_CHANGE": "Terrain change", "OUTPUT_SUMMARY": "Summary"}, 680, 660)
    model.addChildAlgorithm(compare)
    model.updateDestinationParameters()
    model.setHelpContent(TERRAIN_CHANGE_HELP)
    return model


BUILDERS = {"wind_farm_wireline.model3": build_wind_farm, "terrain_change.model3": build_terrain_change}


def main(folder):
    sys.path.insert(0, str(qgis_env.PLUGIN_DIR))
    app, provider = qgis_env.start_qgis()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    status = 0
    for name, build in BUILDERS.items():
        model = build()
        unresolved = [c.childId() for c in model.childAlgorithms().values() if c.algorithm() is None]
        if unresolved:
            print(f"make_visual_models: {name}: children {unresolved} did not resolve; run `make plugin` first",
                  file=sys.stderr)
            status = 1
            continue
        ok, errors = model.validate()
        if not ok:
            print(f"make_visual_models: {name} does not validate:\n" + "\n".join(errors), file=sys.stderr)
            status = 1
            continue
        if not model.toFile(str(folder / name)):
            print(f"make_visual_models: cannot write {folder / name}", file=sys.stderr)
            status = 1
            continue
        print(folder / name)
    qgis_env.stop_qgis(app, provider)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_FOLDER))
