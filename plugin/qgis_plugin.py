"""The QGIS plugin object: adds the Processing provider on start, removes it on unload."""
from qgis.core import QgsApplication

from .provider import PerspectiveProvider


class PerspectiveReliefPlugin:
    """Holds the provider for as long as QGIS has it registered."""

    def __init__(self, iface):
        self.iface = iface
        self.provider = None

    def initProcessing(self):  # noqa: N802 - QGIS's name
        """Register the provider (called by QGIS, also by qgis_process)."""
        if self.provider is None:
            self.provider = PerspectiveProvider()
            QgsApplication.processingRegistry().addProvider(self.provider)

    def initGui(self):  # noqa: N802 - QGIS's name
        """Nothing but the provider: the algorithms live in the Processing toolbox."""
        self.initProcessing()

    def unload(self):
        """Remove the provider."""
        if self.provider is not None:
            QgsApplication.processingRegistry().removeProvider(self.provider)
            self.provider = None
