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
sys.path.insert(0, str(REPO))
from tests import qgis_env  # noqa: E402 - the repository root must be on sys.path first

sys.path.insert(0, str(qgis_env.PLUGIN_DIR))


def main(out_path):
    from qgis.core import QgsApplication

    app, provider = qgis_env.start_qgis(gui=True)  # the provider is held until the end
    alg = QgsApplication.processingRegistry().algorithmById("perspective:render")
    if alg is None:
        print("perspective:render is not registered", file=sys.stderr)
        return 2

    from processing.gui.AlgorithmDialog import AlgorithmDialog
    from qgis.PyQt.QtWidgets import QLabel, QScrollArea

    dialog = AlgorithmDialog(alg.create(), False, None)
    dialog.show()
    dialog.resize(1100, 1000)  # after show(): the dialog restores its saved geometry when shown
    app.processEvents()
    panel = dialog.mainWidget()
    wrappers = sorted(getattr(panel, "wrappers", {}).keys())
    labels = sorted({label.text() for label in dialog.findChildren(QLabel) if label.text()})
    # A label wider than the panel forces a horizontal scrollbar on the parameters.
    widest = max((label.sizeHint().width() for label in panel.findChildren(QLabel) if label.text()), default=0)
    scrollbars = [area.horizontalScrollBar().isVisible() for area in panel.findChildren(QScrollArea)]
    pixmap = dialog.grab()
    saved = pixmap.save(str(out_path), "PNG")
    print(json.dumps({"saved": bool(saved), "width": pixmap.width(), "height": pixmap.height(),
                      "title": dialog.windowTitle(), "wrappers": wrappers, "labels": labels,
                      "widest_label": widest, "horizontal_scrollbar": any(scrollbars)}))
    dialog.close()
    dialog.deleteLater()
    app.processEvents()
    del dialog
    qgis_env.stop_qgis(app, provider)
    return 0 if saved else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "dialog.png"))
