"""Build the toolbox dialog of ``perspective:render`` headless and save a screenshot.

Run as a script by ``test_render_processing.py`` (a GUI ``QgsApplication`` cannot
share a process with the non-GUI one of the ``qgis_app`` fixture)::

    /usr/bin/python3 tests/qgis/dialog_snapshot.py OUT.png

Needs ``QT_QPA_PLATFORM=offscreen`` and the plugin laid out by ``make plugin``.
Prints one JSON line: the dialog's size, its window title and the parameter
widgets it built. Exits non-zero when the algorithm or the dialog cannot be made.
"""
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "build" / "qgis-plugins"))
sys.path.append("/usr/share/qgis/python/plugins")


def main(out_path):
    from qgis.core import QgsApplication

    QgsApplication.setPrefixPath("/usr", True)
    app = QgsApplication([], True)
    app.initQgis()
    from processing.core.Processing import Processing

    Processing.initialize()
    from perspective_relief.provider import PerspectiveProvider

    provider = PerspectiveProvider()  # held until the end: the registry alone does not keep it alive
    QgsApplication.processingRegistry().addProvider(provider)
    alg = QgsApplication.processingRegistry().algorithmById("perspective:render")
    if alg is None:
        print("perspective:render is not registered", file=sys.stderr)
        return 2

    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.PyQt.QtWidgets import QLabel

    dialog = AlgorithmDialog(alg.create(), False, None)
    dialog.show()
    dialog.resize(1100, 1000)  # after show(): the dialog restores its saved geometry when shown
    app.processEvents()
    panel = dialog.mainWidget()
    wrappers = sorted(getattr(panel, "wrappers", {}).keys())
    labels = sorted({label.text() for label in dialog.findChildren(QLabel) if label.text()})
    pixmap = dialog.grab()
    saved = pixmap.save(str(out_path), "PNG")
    print(json.dumps({"saved": bool(saved), "width": pixmap.width(), "height": pixmap.height(),
                      "title": dialog.windowTitle(), "wrappers": wrappers, "labels": labels}))
    dialog.close()
    dialog.deleteLater()
    app.processEvents()
    del dialog
    QgsApplication.processingRegistry().removeProvider(provider)
    app.exitQgis()
    return 0 if saved else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "dialog.png"))
