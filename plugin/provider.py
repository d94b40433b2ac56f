"""The Processing provider ``perspective``: the render algorithm and the shipped model."""
import os

from qgis.core import QgsProcessingModelAlgorithm, QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

from .algorithms.render import RenderAlgorithm

HERE = os.path.dirname(__file__)
MODELS = os.path.join(HERE, "models")
ICON = os.path.join(HERE, "icon.svg")


class PerspectiveProvider(QgsProcessingProvider):
    """Perspective Relief's algorithms."""

    def id(self):
        return "perspective"

    def name(self):
        return "Perspective Relief"

    def longName(self):  # noqa: N802 - QGIS's name
        return "Perspective Relief: terrain as a camera would photograph it"

    def icon(self):
        return QIcon(ICON) if os.path.exists(ICON) else QgsProcessingProvider.icon(self)

    def svgIconPath(self):  # noqa: N802 - QGIS's name
        return ICON if os.path.exists(ICON) else QgsProcessingProvider.svgIconPath(self)

    def supportedOutputRasterLayerExtensions(self):  # noqa: N802 - QGIS's name
        """GeoTIFF only: the outputs carry a colour table, nodata, a mask band, a band unit
        and metadata, which GeoTIFF holds all of; "Save to..." offers no other format."""
        return ["tif"]

    def defaultRasterFileExtension(self):  # noqa: N802 - QGIS's name
        return "tif"

    def loadAlgorithms(self):  # noqa: N802 - QGIS's name
        self.addAlgorithm(RenderAlgorithm())
        for name in sorted(os.listdir(MODELS)) if os.path.isdir(MODELS) else []:
            if not name.endswith(".model3"):
                continue
            model = QgsProcessingModelAlgorithm()
            if model.fromFile(os.path.join(MODELS, name)):
                self.addAlgorithm(model)
