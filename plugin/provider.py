"""The Processing provider ``perspective``: the render algorithm and the shipped model."""
import os

from qgis.core import QgsApplication, QgsProcessingModelAlgorithm, QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

from .algorithms.compare import CompareAlgorithm
from .algorithms.locate import LocateAlgorithm
from .algorithms.maxima import MaximaAlgorithm
from .algorithms.overlay import OverlayAlgorithm
from .algorithms.render import RenderAlgorithm
from .algorithms.render_many import RenderManyAlgorithm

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
        self.addAlgorithm(OverlayAlgorithm())
        self.addAlgorithm(CompareAlgorithm())
        self.addAlgorithm(LocateAlgorithm())
        self.addAlgorithm(RenderManyAlgorithm())
        self.addAlgorithm(MaximaAlgorithm())
        registry = QgsApplication.processingRegistry()
        if registry.providerById(self.id()) is not self:
            # The registry loads a provider before it holds it, so a model's child
            # perspective:render would not resolve yet: the models load once it does.
            registry.providerAdded.connect(self._registered)
            return
        for name in sorted(os.listdir(MODELS)) if os.path.isdir(MODELS) else []:
            if not name.endswith(".model3"):
                continue
            model = QgsProcessingModelAlgorithm()
            if model.fromFile(os.path.join(MODELS, name)):
                self.addAlgorithm(model)

    def _registered(self, provider_id):
        if provider_id != self.id():
            return
        QgsApplication.processingRegistry().providerAdded.disconnect(self._registered)
        self.refreshAlgorithms()
