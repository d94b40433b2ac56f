"""The Processing provider ``perspective``."""
import os

from qgis.core import QgsProcessingProvider
from qgis.PyQt.QtGui import QIcon

from .algorithms.compare import CompareAlgorithm
from .algorithms.locate import LocateAlgorithm
from .algorithms.overlay import OverlayAlgorithm
from .algorithms.render import RenderAlgorithm


class PerspectiveProvider(QgsProcessingProvider):
    """Perspective Relief's algorithms."""

    def id(self):
        return "perspective"

    def name(self):
        return "Perspective Relief"

    def longName(self):  # noqa: N802 - QGIS's name
        return "Perspective Relief: terrain as a camera would photograph it"

    def icon(self):
        path = os.path.join(os.path.dirname(__file__), "icon.svg")
        return QIcon(path) if os.path.exists(path) else QgsProcessingProvider.icon(self)

    def loadAlgorithms(self):  # noqa: N802 - QGIS's name
        self.addAlgorithm(RenderAlgorithm())
        self.addAlgorithm(OverlayAlgorithm())
        self.addAlgorithm(CompareAlgorithm())
        self.addAlgorithm(LocateAlgorithm())
