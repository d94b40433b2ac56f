"""Generate ``plugin/models/render_with_hillshade.model3``, a Processing model that
chains QGIS's ``native:hillshade`` into ``perspective:render``.

Run after ``make plugin`` (the model's child ``perspective:render`` is resolved
from the laid-out plugin in ``build/qgis-plugins``)::

    /usr/bin/python3 scripts/make_model.py [OUT.model3]

then ``make plugin`` again, which copies ``plugin/models/`` into the plugin.

The model's inputs: DEM, OBSERVER, TARGET or AZIMUTH, OBSERVER_HEIGHT,
FOCAL_LENGTH, IMAGE_WIDTH, MAX_DISTANCE (passed to the render) and Z_FACTOR,
LIGHT_AZIMUTH, LIGHT_ALTITUDE (passed to the hillshade). Z_FACTOR left empty
(or 0) is worked out from the DEM: 1 / (111320 cos(latitude)) for a DEM in
degrees, 1 for one in metres (see Z_FACTOR_EXPRESSION). The DEM feeds both children; the hillshade's output feeds the
render's HILLSHADE. Its outputs are the render's three rasters, named
``render:OUTPUT_VIEW``, ``render:OUTPUT_DISTANCE`` and ``render:OUTPUT_CLASSES``
(QGIS names a model output ``<child id>:<output name>``).
"""
import os
import sys
from pathlib import Path
from xml.dom import minidom

# Qt orders an XML element's attributes by a hash that is seeded afresh in each
# process unless told otherwise; the file is also written with its attributes
# sorted (see canonical_xml), so that a rerun rewrites it byte for byte.
os.environ["QT_HASH_SEED"] = "0"

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from scripts import qgis_env  # noqa: E402 - the repository root must be on sys.path first

DEFAULT_OUT = REPO / "plugin" / "models" / "render_with_hillshade.model3"
PLUGIN_DIR = qgis_env.PLUGIN_DIR

MODEL_NAME = "render_with_hillshade"
MODEL_GROUP = "Perspective Relief"
HILLSHADE_ID = "hillshade"
RENDER_ID = "render"
OUTPUTS = {
    "OUTPUT_VIEW": "Perspective view",
    "OUTPUT_DISTANCE": "Distance from the observer (m)",
    "OUTPUT_CLASSES": "Distance classes",
}

HELP = {
    "ALG_DESC": (
        "Renders a perspective view of a DEM draped with a hillshade made by QGIS's own Hillshade "
        "(native:hillshade), instead of the hillshade perspective:render computes by itself. "
        "The DEM feeds both steps; the hillshade's brightness (0-255) sets the shade classes of the view."
    ),
    "ALG_CREATOR": "Perspective Relief",
    "ALG_HELP_CREATOR": "Perspective Relief",
    "ALG_VERSION": "1",
    "SHORT_DESCRIPTION": "Hillshade (native:hillshade) then perspective view (perspective:render).",
    "DEM": "DEM, heights in metres, in any CRS.",
    "OBSERVER": "Where the camera stands; any CRS.",
    "TARGET": "The point the camera looks toward; any CRS. Give this or AZIMUTH.",
    "AZIMUTH": "Direction of view, degrees clockwise from true north, instead of a TARGET.",
    "OBSERVER_HEIGHT": "Eye above the ground, metres. The paper suggests 5-10 m when the first 100 m "
                       "fill half the picture.",
    "FOCAL_LENGTH": "Focal length, millimetres, on 24 x 36 mm film (34 mm by default; 50 mm is the normal lens).",
    "IMAGE_WIDTH": "Width of the view in pixels; the height follows the 24 x 36 mm film.",
    "MAX_DISTANCE": "Reach of the view, metres.",
    "Z_FACTOR": (
        "Z factor of the hillshade: vertical units per horizontal unit of the DEM's CRS. Leave it empty "
        "(or 0) and the model works it out: a DEM whose extent lies within -180..360 by -90..90 is taken "
        "to be in degrees and gets 1 / (111320 x cos(latitude)) at its middle latitude (0.00000898 at the "
        "equator, 0.0000112 at 37 degrees, 0.0000127 at 45 degrees), any other DEM 1 (metres). "
        "QGIS's Hillshade does not convert degrees to metres by itself: with 1, a geographic DEM's slopes "
        "are exaggerated about 100 000 times and the hillshade comes out black on every slope facing "
        "away from the light. Give a value to override (e.g. 0.3048 for a DEM in feet on a metre grid)."
    ),
    "LIGHT_AZIMUTH": "Azimuth of the light of the hillshade, degrees clockwise from north (315: north-west).",
    "LIGHT_ALTITUDE": "Altitude of the light of the hillshade above the horizon, degrees.",
    "render:OUTPUT_VIEW": "The perspective image (16 s + d, with its palette).",
    "render:OUTPUT_DISTANCE": "Distance from the observer to the terrain seen in each pixel, metres.",
    "render:OUTPUT_CLASSES": "Distance class 1-16 (0 for the sky), with its legend.",
}


# The hillshade's Z factor: the model input when given (> 0); else, for a DEM whose
# extent lies within -180..360 by -90..90 (degrees: no projected DEM in metres is
# that small around its CRS's origin), metres per degree of longitude at the
# DEM's middle latitude, inverted; else 1. (QGIS 3.22's layer_property() cannot
# read a model input's CRS, so the extent, @DEM_minx etc., tells degrees apart.)
Z_FACTOR_EXPRESSION = (
    "if(coalesce(@Z_FACTOR, 0) > 0, @Z_FACTOR, "
    "if(@DEM_minx >= -180 and @DEM_maxx <= 360 and @DEM_miny >= -90 and @DEM_maxy <= 90, "
    "1 / (111320 * cos(radians((@DEM_miny + @DEM_maxy) / 2))), 1))"
)


def canonical_xml(text):
    """`text` with every element's attributes in alphabetical order, two-space indents."""
    document = minidom.parseString(text)

    def drop_blanks(node):  # the indentation of `text`; toprettyxml indents afresh
        for child in list(node.childNodes):
            if child.nodeType == child.TEXT_NODE and not child.data.strip():
                node.removeChild(child)
            else:
                drop_blanks(child)

    drop_blanks(document)
    for element in document.getElementsByTagName("*"):
        items = sorted(element.attributes.items())
        for name, _ in items:
            element.removeAttribute(name)
        for name, value in items:
            element.setAttribute(name, value)
    body = document.documentElement.toprettyxml(indent="  ")
    doctype = "<!DOCTYPE model>\n" if document.doctype is not None else ""
    return doctype + body


def model_input(key, default):
    """The source of a child's value from the model's input `key`, whose default is `default`: QGIS 3.22
    hands a child an input left out of the run (processing.run, qgis_process) as NULL, whose own default
    then stands instead of the model's, so the value comes through an expression that falls back on it."""
    from qgis.core import QgsProcessingModelChildParameterSource as Source

    if default is None:
        return Source.fromModelParameter(key)
    return Source.fromExpression(f"coalesce(@{key}, {default!r})")


def _static_defaults(child):
    """Give each mandatory input without a source its default as a fixed value, as the
    model designer does; a model leaving one without a source does not validate."""
    from qgis.core import QgsProcessingDestinationParameter, QgsProcessingParameterDefinition
    from qgis.core import QgsProcessingModelChildParameterSource as Source

    for definition in child.algorithm().parameterDefinitions():
        if isinstance(definition, QgsProcessingDestinationParameter) or definition.name() in child.parameterSources():
            continue
        if definition.flags() & QgsProcessingParameterDefinition.FlagOptional:
            continue
        child.addParameterSources(definition.name(), [Source.fromStaticValue(definition.defaultValue())])


def build_model():
    """The model, built with the registry holding native:hillshade and perspective:render."""
    from qgis.core import (
        QgsProcessingModelAlgorithm,
        QgsProcessingModelChildAlgorithm,
        QgsProcessingModelChildParameterSource as Source,
        QgsProcessingModelOutput,
        QgsProcessingModelParameter,
        QgsProcessingParameterNumber,
        QgsProcessingParameterPoint,
        QgsProcessingParameterRasterLayer,
    )
    from qgis.PyQt.QtCore import QPointF
    from perspective_relief.algorithms.render import number_parameter

    model = QgsProcessingModelAlgorithm(MODEL_NAME, MODEL_GROUP)
    model.setName(MODEL_NAME)
    model.setGroup(MODEL_GROUP)

    def add_input(definition, x, y):
        component = QgsProcessingModelParameter(definition.name())
        component.setDescription(definition.description())
        component.setPosition(QPointF(x, y))
        model.addModelParameter(definition, component)

    double = QgsProcessingParameterNumber.Double
    add_input(QgsProcessingParameterRasterLayer("DEM", "DEM (heights in metres)"), 120, 60)
    add_input(QgsProcessingParameterNumber("Z_FACTOR", "Hillshade Z factor (empty: from the DEM, degrees "
                                           "or metres)", double, None, True, 0.0, 1000000.0), 120, 140)
    add_input(QgsProcessingParameterNumber("LIGHT_AZIMUTH", "Hillshade light azimuth (degrees)", double,
                                           315.0, False, 0.0, 360.0), 120, 220)
    add_input(QgsProcessingParameterNumber("LIGHT_ALTITUDE", "Hillshade light altitude (degrees)", double,
                                           45.0, False, 0.0, 90.0), 120, 300)
    add_input(QgsProcessingParameterPoint("OBSERVER", "Observer"), 520, 60)
    add_input(QgsProcessingParameterPoint("TARGET", "Target (the camera looks toward it)", optional=True), 720, 60)
    # The render's own inputs as its parameter table defines them (perspective_relief.limits).
    for key, x, y in (("AZIMUTH", 920, 60), ("OBSERVER_HEIGHT", 520, 220), ("FOCAL_LENGTH", 720, 220),
                      ("IMAGE_WIDTH", 520, 140), ("MAX_DISTANCE", 720, 140)):
        add_input(number_parameter(key), x, y)

    hillshade = QgsProcessingModelChildAlgorithm("native:hillshade")
    hillshade.setChildId(HILLSHADE_ID)
    hillshade.setDescription("Hillshade")
    hillshade.setPosition(QPointF(320, 380))
    hillshade.addParameterSources("INPUT", [Source.fromModelParameter("DEM")])
    hillshade.addParameterSources("Z_FACTOR", [Source.fromExpression(Z_FACTOR_EXPRESSION)])
    hillshade.addParameterSources("AZIMUTH", [model_input("LIGHT_AZIMUTH", 315.0)])
    hillshade.addParameterSources("V_ANGLE", [model_input("LIGHT_ALTITUDE", 45.0)])
    # OUTPUT is no model output: the hillshade goes to a temporary file.
    _static_defaults(hillshade)
    model.addChildAlgorithm(hillshade)

    render = QgsProcessingModelChildAlgorithm("perspective:render")
    render.setChildId(RENDER_ID)
    render.setDescription("Render perspective view")
    render.setPosition(QPointF(620, 480))
    render.addParameterSources("DEM", [Source.fromModelParameter("DEM")])
    render.addParameterSources("HILLSHADE", [Source.fromChildOutput(HILLSHADE_ID, "OUTPUT")])
    render.addParameterSources("OBSERVER", [Source.fromModelParameter("OBSERVER")])
    for key in ("TARGET", "AZIMUTH", "OBSERVER_HEIGHT", "FOCAL_LENGTH"):
        render.addParameterSources(key, [Source.fromModelParameter(key)])
    render.addParameterSources("IMAGE_WIDTH", [Source.fromModelParameter("IMAGE_WIDTH")])
    render.addParameterSources("MAX_DISTANCE", [Source.fromModelParameter("MAX_DISTANCE")])
    _static_defaults(render)
    outputs = {}
    for index, (name, description) in enumerate(OUTPUTS.items()):
        output = QgsProcessingModelOutput(name, description)
        output.setChildId(RENDER_ID)
        output.setChildOutputName(name)
        output.setMandatory(False)
        output.setPosition(QPointF(860, 420 + 60 * index))
        outputs[name] = output
    render.setModelOutputs(outputs)
    model.addChildAlgorithm(render)
    model.updateDestinationParameters()
    model.setHelpContent(HELP)
    return model


def main(out_path):
    sys.path.insert(0, str(PLUGIN_DIR))
    app, provider = qgis_env.start_qgis()
    model = build_model()
    for child_id in (HILLSHADE_ID, RENDER_ID):
        if model.childAlgorithm(child_id).algorithm() is None:
            print(f"make_model: child {child_id} did not resolve; run `make plugin` first", file=sys.stderr)
            return 1
    ok, errors = model.validate()
    if not ok:
        print("make_model: the model does not validate:\n" + "\n".join(errors), file=sys.stderr)
        return 1
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    document = model.toVariant()
    from qgis.core import QgsXmlUtils
    from qgis.PyQt.QtXml import QDomDocument

    xml = QDomDocument("model")
    xml.appendChild(QgsXmlUtils.writeVariant(document, xml))
    try:
        out_path.write_text(canonical_xml(xml.toString(2)), encoding="utf-8")
    except OSError as error:
        print(f"make_model: cannot write {out_path}: {error}", file=sys.stderr)
        return 1
    print(out_path)
    qgis_env.stop_qgis(app, provider)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else DEFAULT_OUT))
