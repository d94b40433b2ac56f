"""QGIS styles of the outputs: the labelled legend of the distance-class layer.

QGIS only; no array maths.
"""
from qgis.core import QgsPalettedRasterRenderer, QgsRasterLayer
from qgis.PyQt.QtGui import QColor
from qgis.PyQt.QtXml import QDomDocument

from . import raster_io


def classes_renderer(layer: QgsRasterLayer, colors, labels, zero_label="sky") -> QgsPalettedRasterRenderer:
    """Paletted renderer of a distance-class layer: class k (1-16) labelled with its distance range.

    `colors` holds at least 17 RGB rows, 0 being the sky; `labels` the 16 class
    labels. Gaps (class 255) are the layer's nodata, so QGIS leaves them clear.
    """
    classes = [QgsPalettedRasterRenderer.Class(0, QColor(*[int(c) for c in colors[0]]), zero_label)]
    for value, label in enumerate(labels, start=1):
        classes.append(QgsPalettedRasterRenderer.Class(value, QColor(*[int(c) for c in colors[value]]), label))
    return QgsPalettedRasterRenderer(layer.dataProvider(), 1, classes)



def write_classes_style(raster_path: str, colors, labels, zero_label="sky") -> str:
    """Write ``<raster>.qml`` beside the class raster, so QGIS loads it with its legend."""
    layer = QgsRasterLayer(raster_path, "classes", "gdal")
    if not layer.isValid():
        raise RuntimeError(f"QGIS cannot open {raster_path} to style it")
    layer.setRenderer(classes_renderer(layer, colors, labels, zero_label))
    document = QDomDocument()
    error = layer.exportNamedStyle(document)
    if error:
        raise RuntimeError(f"QGIS cannot export the style of {raster_path}: {error}")
    stem = raster_path.rsplit(".", 1)[0]
    return raster_io.write_text(stem + ".qml", document.toString())
