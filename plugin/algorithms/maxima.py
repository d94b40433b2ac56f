"""Processing algorithm ``perspective:demmaxima``: a DEM's maxima file, which lets perspective:render
leave unread the far terrain the near skyline hides.

Parameters are read here; the maxima are :func:`perspective_relief.api.build_maxima`'s
(:mod:`perspective_relief.culling`).
"""
from qgis.core import (
    QgsProcessingException,
    QgsProcessingParameterBand,
    QgsProcessingParameterRasterDestination,
)

from .. import api, raster_io
from .base import PerspectiveAlgorithm, RasterParameter


class MaximaAlgorithm(PerspectiveAlgorithm):
    """Build a DEM's maxima file for perspective:render's DEM_MAXIMA."""

    NAME = "demmaxima"
    DISPLAY_NAME = "Build DEM maxima (for long views on fine DEMs)"
    TAGS = "perspective,dem,maxima,culling,hidden,fine,lidar,long,reach,speed"

    DEM = "DEM"
    DEM_BAND = "DEM_BAND"
    OUTPUT = "OUTPUT"

    def shortHelpString(self):  # noqa: N802 - QGIS's name
        return self.tr(
            "Reads the whole DEM once and writes, as a small GeoTIFF, the highest height of each block of "
            "32 x 32 cells (NaN where a block holds nodata). Give it to 'Render perspective view' as DEM_MAXIMA: "
            "the render then reads the terrain near the observer first, and leaves unread the far pieces of "
            "the DEM that these maxima prove hidden behind that near skyline. The view is the one a full read "
            "gives; on a fine DEM (1 to 10 m) seen over a near ridge, far less of it is read. Build it again "
            "after the DEM changes: a render refuses maxima whose DEM has another size or grid, or other "
            "heights where it checks a few blocks.")

    def initAlgorithm(self, config=None):  # noqa: N802 - QGIS's name
        self.addParameter(RasterParameter(self.DEM, self.tr("DEM")))
        self.addParameter(QgsProcessingParameterBand(self.DEM_BAND, self.tr("DEM band"), 1, self.DEM, optional=True))
        self.addParameter(QgsProcessingParameterRasterDestination(self.OUTPUT, self.tr("DEM maxima")))

    def _checked_inputs(self, parameters, context):
        """The DEM's file, its band and the output checked (api.check_maxima), nothing written: (the DEM's
        RasterInput, the band, the output's path)."""
        dem = self.raster(parameters, self.DEM, context)
        if dem is None or dem.provider != "gdal":
            raise QgsProcessingException(self.tr("DEM: the layer could not be loaded as a raster file GDAL reads; "
                                                 "give the DEM's file"))
        band = self.parameterAsInt(parameters, self.DEM_BAND, context) or 1
        target = self.parameterAsOutputLayer(parameters, self.OUTPUT, context)
        try:
            api.check_maxima(dem.path, target, dem_band=band)
        except api.ParameterError as error:
            raise QgsProcessingException(str(error)) from None
        return dem, band, target

    def processAlgorithm(self, parameters, context, feedback):  # noqa: N802 - QGIS's name
        self._check_writes(parameters, context)
        dem, band, target = self._checked_inputs(parameters, context)

        def progress(fraction):
            feedback.setProgress(100.0 * fraction)
            return not feedback.isCanceled()

        try:
            api.build_maxima(dem.path, target, dem_band=band, progress=progress)
        except api.Cancelled:
            feedback.reportError(self.tr("Cancelled: nothing was written."))
            return {}
        except api.ParameterError as error:
            raise QgsProcessingException(str(error)) from None
        except (OSError, RuntimeError, ValueError) as error:
            raise QgsProcessingException(self.tr(f"Building the DEM maxima failed: {error}")) from None
        info = raster_io.describe(dem.path)
        feedback.pushInfo(self.tr(f"Wrote the maxima of {info.width:,} x {info.height:,} cells to {target}."))
        return {self.OUTPUT: target}
