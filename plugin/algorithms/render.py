"""Processing algorithm ``perspective:render``: DEM, hillshade and observer in,
perspective image, distance raster and distance classes out.

Parameters are read and layers fetched here; every computation happens in
:mod:`perspective_relief.api` and the C++ core.
"""
import os

from qgis.core import (
    QgsProcessing,
    QgsProcessingAlgorithm,
    QgsProcessingException,
    QgsProcessingLayerPostProcessorInterface,
    QgsProcessingOutputLayerDefinition,
    QgsProcessingParameterBand,
    QgsProcessingParameterBoolean,
    QgsProcessingParameterColor,
    QgsProcessingParameterDefinition,
    QgsProcessingParameterNumber,
    QgsProcessingParameterPoint,
    QgsProcessingParameterRasterDestination,
    QgsProcessingParameterRasterLayer,
    QgsProcessingParameterString,
    QgsRasterLayer,
)
from qgis.PyQt.QtCore import QCoreApplication
from qgis.PyQt.QtGui import QColor

from .. import api, limits, outputs, palette, raster_io, styles

OUTPUT_KEYS = {"view": "OUTPUT_VIEW", "distance": "OUTPUT_DISTANCE", "classes": "OUTPUT_CLASSES"}
COLOR_KEYS = {
    "near_dark": "COLOR_NEAR_DARK",
    "near_bright": "COLOR_NEAR_BRIGHT",
    "far_dark": "COLOR_FAR_DARK",
    "far_bright": "COLOR_FAR_BRIGHT",
    "sky_horizon": "COLOR_SKY_HORIZON",
    "sky_top": "COLOR_SKY_TOP",
}
# Post-processors must outlive the algorithm object until QGIS has loaded the layers.
_POST_PROCESSORS = {}


class ClassesLegend(QgsProcessingLayerPostProcessorInterface):
    """Gives the loaded distance-class layer its labelled legend."""

    def __init__(self, colors, labels):
        super().__init__()
        self.colors = colors
        self.labels = labels

    def postProcessLayer(self, layer, context, feedback):  # noqa: N802 - QGIS's name
        if isinstance(layer, QgsRasterLayer) and layer.isValid():
            layer.setRenderer(styles.classes_renderer(layer, self.colors, self.labels))
            layer.triggerRepaint()


class RenderAlgorithm(QgsProcessingAlgorithm):
    """Render a perspective view of a DEM from an observer toward a target."""

    DEM = "DEM"
    DEM_BAND = "DEM_BAND"
    HILLSHADE = "HILLSHADE"
    OBSERVER = "OBSERVER"
    OBSERVER_HEIGHT = "OBSERVER_HEIGHT"
    TARGET = "TARGET"
    AZIMUTH = "AZIMUTH"
    FOCAL_LENGTH = "FOCAL_LENGTH"
    FILM_WIDTH = "FILM_WIDTH"
    FILM_HEIGHT = "FILM_HEIGHT"
    IMAGE_WIDTH = "IMAGE_WIDTH"
    MAX_DISTANCE = "MAX_DISTANCE"
    CURVATURE = "CURVATURE"
    REFRACTION = "REFRACTION"
    DISTANCE_BREAKS = "DISTANCE_BREAKS"
    LIGHT_AZIMUTH = "LIGHT_AZIMUTH"
    LIGHT_ALTITUDE = "LIGHT_ALTITUDE"
    SAMPLING_GROWTH = "SAMPLING_GROWTH"
    SAMPLING_MIN_STEP = "SAMPLING_MIN_STEP"
    SAMPLING_MAX_STEP = "SAMPLING_MAX_STEP"
    OUTPUT_VIEW = "OUTPUT_VIEW"
    OUTPUT_DISTANCE = "OUTPUT_DISTANCE"
    OUTPUT_CLASSES = "OUTPUT_CLASSES"

    def __init__(self):
        super().__init__()
        self.job = {}

    def tr(self, text):
        return QCoreApplication.translate("RenderAlgorithm", text)

    def createInstance(self):  # noqa: N802 - QGIS's name
        return RenderAlgorithm()

    def name(self):
        return "render"

    def displayName(self):  # noqa: N802 - QGIS's name
        return self.tr("Render perspective view")

    def tags(self):
        return self.tr("perspective,view,visibility,viewshed,landscape,visual impact,panorama,photomontage,"
                       "camera,photogrammetry,collinearity,hillshade,dem,terrain,distance").split(",")

    def shortHelpString(self):  # noqa: N802 - QGIS's name
        breaks = ", ".join(f"{b:g}" for b in palette.default_breaks(15000.0))
        return self.tr(
            "Renders the terrain of a DEM as a camera of known geometry would photograph it from an "
            "observer toward a target, after the terrestrial-photogrammetry method of the Lefka Ori paper: "
            "the shot is horizontal, each image column is one azimuth, the DEM and hillshade are read with "
            "bilinear interpolation at exponentially growing distances, the collinearity equations project, "
            "and the image fills front to back.\n\n"
            "Inputs: a DEM in any CRS (projected or geographic; heights in metres), an optional hillshade "
            "(brightness 0-255; without one, a hillshade is computed over the area in view, lit from 45 "
            "degrees left of the view direction and 45 degrees above the horizon), the observer point and "
            "either a target point or an azimuth (degrees clockwise from true north). Points may be in any CRS.\n\n"
            "Camera: focal length and film size in millimetres (default 34 mm on 24 x 36 mm film). The image "
            "width is in pixels and the height follows the film's aspect. For a print, width = print width / "
            "pixel size: the paper's rule of a 0.1 mm printed pixel gives 360 px for a 36 mm print and 2000 px "
            "for 20 cm; 0.25 mm is still satisfactory (800 px for 20 cm).\n\n"
            "Outputs: the perspective image, one byte a pixel with value 16 s + d, d the distance class (0 "
            "near to 15 far) and s the shade class (1 dark to 15 bright), s = 0 being the sky graded with "
            "elevation, coloured by a 256-entry palette interpolated in hue, saturation and intensity between "
            "four corner colours; the distance from the observer in metres (map distance, nodata for sky); "
            "and the distance class 1-16 (0 for sky) with a legend of distance ranges. Images are in film "
            "millimetres with the principal point at (0, 0), and carry the observer, camera and settings "
            "as metadata.\n\n"
            f"Distance breaks: 15 increasing distances in metres; the default, for 15 km, is {breaks} "
            "(geometric, scaled to the maximum distance): fine classes in the foreground, coarse in the "
            "background.\n\n"
            "Curvature and refraction lower distant ground by (1 - k) d^2 / 2R. The sampling parameters "
            "(advanced) default to sub-pixel accuracy: a step of 8 pixel angles (at least 0.75 %) times the "
            "distance, between the minimum step and half a DEM cell, with each exposed crest located between "
            "samples; "
            "far samples read coarser levels of the DEM once a pixel's footprint outgrows a cell."
        )

    def initAlgorithm(self, config=None):  # noqa: N802 - QGIS's name
        self.addParameter(QgsProcessingParameterRasterLayer(self.DEM, self.tr("DEM (heights in metres)")))
        # Optional with a default: QGIS 3.22 rejects a missing required band even when it has a default.
        self.addParameter(QgsProcessingParameterBand(self.DEM_BAND, self.tr("DEM band"), 1, self.DEM, optional=True))
        self.addParameter(QgsProcessingParameterRasterLayer(
            self.HILLSHADE, self.tr("Hillshade (0-255; computed when absent)"), optional=True))
        self.addParameter(QgsProcessingParameterPoint(self.OBSERVER, self.tr("Observer")))
        self._number(self.OBSERVER_HEIGHT, 1.5)
        self.addParameter(QgsProcessingParameterPoint(
            self.TARGET, self.tr("Target (the camera looks toward it)"), optional=True))
        self._number(self.AZIMUTH, None, optional=True)
        self._number(self.FOCAL_LENGTH, 34.0)
        self._number(self.FILM_WIDTH, 36.0)
        self._number(self.FILM_HEIGHT, 24.0)
        self._number(self.IMAGE_WIDTH, 1200, integer=True)
        self._number(self.MAX_DISTANCE, 15000.0)
        self.addParameter(QgsProcessingParameterBoolean(self.CURVATURE, self.tr("Earth curvature"), True))
        self._number(self.REFRACTION, 0.13)
        self.addParameter(QgsProcessingParameterString(
            self.DISTANCE_BREAKS, self.tr("Distance breaks: 15 increasing distances (m), comma-separated "
                                          "(empty: geometric default)"), "", optional=True))
        self._number(self.LIGHT_AZIMUTH, None, optional=True, advanced=True)
        # The advanced parameters are optional with defaults, so that a model need not fix their values.
        self._number(self.LIGHT_ALTITUDE, 45.0, optional=True, advanced=True)
        defaults = api.SAMPLING_DEFAULTS
        self._number(self.SAMPLING_GROWTH, defaults["growth_pixels"], optional=True, advanced=True)
        self._number(self.SAMPLING_MIN_STEP, defaults["min_step"], optional=True, advanced=True)
        self._number(self.SAMPLING_MAX_STEP, defaults["max_step_cells"], optional=True, advanced=True)
        for name, key in COLOR_KEYS.items():
            parameter = QgsProcessingParameterColor(
                key, self.tr(f"Palette: {name.replace('_', ' ')}"), QColor(palette.DEFAULT_COLORS[name]),
                opacityEnabled=False, optional=True)
            parameter.setFlags(parameter.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
            self.addParameter(parameter)
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT_VIEW, self.tr("Perspective view"), optional=True, createByDefault=True))
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT_DISTANCE, self.tr("Distance from the observer (m)"), optional=True, createByDefault=True))
        self.addParameter(QgsProcessingParameterRasterDestination(
            self.OUTPUT_CLASSES, self.tr("Distance classes"), optional=True, createByDefault=True))

    def _number(self, key, default, optional=False, integer=False, advanced=False):
        """A numeric parameter with the description and range of limits.NUMBERS, which the API enforces too."""
        description, minimum, maximum = limits.NUMBERS[key]
        kind = QgsProcessingParameterNumber.Integer if integer else QgsProcessingParameterNumber.Double
        parameter = QgsProcessingParameterNumber(key, self.tr(description), kind, default, optional, minimum, maximum)
        if advanced:
            parameter.setFlags(parameter.flags() | QgsProcessingParameterDefinition.FlagAdvanced)
        self.addParameter(parameter)

    def prepareAlgorithm(self, parameters, context, feedback):  # noqa: N802 - QGIS's name
        # QGIS 3.22 reports an exception raised here only to the feedback: processing.run then raises
        # "There were errors executing the algorithm" without its text. So the error is kept and
        # raised from processAlgorithm, whose exceptions reach processing.run's caller as they are.
        self.failure = None
        self.job, self.destinations = {}, {}
        try:
            self._prepare(parameters, context)
        except QgsProcessingException as error:
            self.failure = str(error.args[0]) if error.args else str(error)
        return True

    def _prepare(self, parameters, context):
        dem = self.parameterAsRasterLayer(parameters, self.DEM, context)
        if dem is None or not dem.isValid():
            raise QgsProcessingException(self.tr("DEM: the layer could not be loaded; give a raster file GDAL reads"))
        crs = dem.crs()
        if not crs.isValid():
            raise QgsProcessingException(self.tr(
                "DEM: the layer has no CRS; assign one (Layer Properties > Source, or gdal_edit.py -a_srs EPSG:n)"))
        job = {
            "dem": self._file_of(dem, self.DEM),
            "dem_crs": crs.toWkt(crs.WKT_PREFERRED),
            "dem_band": self.parameterAsInt(parameters, self.DEM_BAND, context) or 1,
        }
        observer = self.parameterAsPoint(parameters, self.OBSERVER, context, crs)
        job["observer"] = (observer.x(), observer.y())
        if self._given(parameters, self.TARGET):
            target = self.parameterAsPoint(parameters, self.TARGET, context, crs)
            job["target"] = (target.x(), target.y())
        if self._given(parameters, self.AZIMUTH):
            job["azimuth"] = self.parameterAsDouble(parameters, self.AZIMUTH, context)
        hillshade = self.parameterAsRasterLayer(parameters, self.HILLSHADE, context)
        if hillshade is not None:
            job["hillshade"] = self._file_of(hillshade, self.HILLSHADE)
            if hillshade.crs().isValid():
                job["hillshade_crs"] = hillshade.crs().toWkt(crs.WKT_PREFERRED)
        if self._given(parameters, self.LIGHT_AZIMUTH):
            job["light_azimuth"] = self.parameterAsDouble(parameters, self.LIGHT_AZIMUTH, context)
        for key in (self.OBSERVER_HEIGHT, self.FOCAL_LENGTH, self.FILM_WIDTH, self.FILM_HEIGHT,
                    self.MAX_DISTANCE, self.REFRACTION):
            job[key.lower()] = self.parameterAsDouble(parameters, key, context)
        if self._given(parameters, self.LIGHT_ALTITUDE):
            job["light_altitude"] = self.parameterAsDouble(parameters, self.LIGHT_ALTITUDE, context)
        job["image_width"] = self.parameterAsInt(parameters, self.IMAGE_WIDTH, context)
        job["curvature"] = self.parameterAsBoolean(parameters, self.CURVATURE, context)
        job["distance_breaks"] = self.parameterAsString(parameters, self.DISTANCE_BREAKS, context)
        sampling = {"growth_pixels": self.SAMPLING_GROWTH, "min_step": self.SAMPLING_MIN_STEP,
                    "max_step_cells": self.SAMPLING_MAX_STEP}
        job["sampling"] = {name: self.parameterAsDouble(parameters, key, context)
                           for name, key in sampling.items() if self._given(parameters, key)}
        job["colors"] = {name: self.parameterAsColor(parameters, key, context).name()
                         for name, key in COLOR_KEYS.items() if self._given(parameters, key)}
        wanted = {name: self.parameterAsOutputLayer(parameters, key, context) for name, key in OUTPUT_KEYS.items()}
        inputs = [job["dem"]] + ([job["hillshade"]] if "hillshade" in job else [])
        try:
            destinations = outputs.check_destinations(wanted, inputs, require_one=True)
        except outputs.OutputError as error:
            raise QgsProcessingException(str(error)) from None
        self.job = job
        self.destinations = {name: wanted[name] for name in destinations}

    def checkParameterValues(self, parameters, context):  # noqa: N802 - QGIS's name
        """Range errors that name the parameter and the range to use, before QGIS's generic check."""
        for definition in self.parameterDefinitions():
            if not isinstance(definition, QgsProcessingParameterNumber):
                continue
            key = definition.name()
            if not self._given(parameters, key):
                continue
            try:
                value = float(parameters[key])
            except (TypeError, ValueError):
                continue
            if not definition.minimum() <= value <= definition.maximum():
                return False, self.tr(f"{key}: {value:g} is out of range; give a value from "
                                      f"{definition.minimum():g} to {definition.maximum():g} "
                                      f"({definition.description()})")
        # Checked here too, not only in prepareAlgorithm, whose errors processing.run reports without their text.
        dem = self.parameterAsRasterLayer(parameters, self.DEM, context) if self._given(parameters, self.DEM) else None
        source = parameters.get(self.DEM)
        if (dem is None or not dem.isValid()) and isinstance(source, str) and source:
            # A missing file, a vector or anything else GDAL does not read as a raster: GDAL's own reason.
            try:
                raster_io.describe(source)
            except raster_io.RasterError as error:
                return False, self.tr(f"DEM: {str(error).rstrip('.')}; give a raster file that GDAL reads")
        if dem is not None and dem.isValid() and not dem.crs().isValid():
            return False, self.tr("DEM: the layer has no CRS; assign one (Layer Properties > Source, "
                                  "or gdal_edit.py -a_srs EPSG:n)")
        for key in OUTPUT_KEYS.values():
            value = parameters.get(key)
            if isinstance(value, QgsProcessingOutputLayerDefinition):
                value = value.sink.staticValue()
            if (isinstance(value, str) and value and value != QgsProcessing.TEMPORARY_OUTPUT
                    and os.path.splitext(value)[1].lower() not in (".tif", ".tiff")):
                return False, self.tr(f"{key}: only GeoTIFF is written; give a .tif file name")
        return super().checkParameterValues(parameters, context)

    @staticmethod
    def _given(parameters, key):
        value = parameters.get(key)
        return value is not None and value != ""

    def _file_of(self, layer, key):
        if layer.providerType() != "gdal":
            raise QgsProcessingException(self.tr(
                f"{key}: the layer must be a raster file read by GDAL; save it as a GeoTIFF first"))
        return layer.source()

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802 - QGIS's name
        if getattr(self, "failure", None):
            raise QgsProcessingException(self.failure)

        def progress(fraction):
            feedback.setProgress(100.0 * fraction)
            return not feedback.isCanceled()

        try:
            result = api.render(outputs=tuple(self.destinations), progress=progress, **self.job)
            if feedback.isCanceled():
                return {}
            written = api.save(result, **self.destinations)
            if "classes" in written:
                colors = api.class_colors(result.palette)
                styles.write_classes_style(written["classes"], colors, result.labels)
                if context.willLoadLayerOnCompletion(written["classes"]):
                    legend = ClassesLegend(colors, result.labels)
                    _POST_PROCESSORS[written["classes"]] = legend
                    context.layerToLoadOnCompletionDetails(written["classes"]).setPostProcessor(legend)
        except api.Cancelled:
            feedback.reportError(self.tr("Cancelled: nothing was written."))
            return {}
        except api.ParameterError as error:
            raise QgsProcessingException(str(error)) from None
        except (OSError, RuntimeError, ValueError, raster_io.RasterError) as error:
            raise QgsProcessingException(self.tr(f"Render failed: {error}")) from None
        feedback.pushInfo(self.tr(
            f"Rendered {result.camera.image_width} x {result.camera.image_height} px toward azimuth "
            f"{result.camera.azimuth:.3f} deg; read {result.cells_read} of {result.cells_total} DEM cells; "
            f"core {result.timings['core']:.2f} s."))
        return {OUTPUT_KEYS[name]: path for name, path in written.items()}
