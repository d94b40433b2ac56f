"""Render ``plugin/icon.svg`` to ``plugin/icon.png`` (128 x 128), the icon that
``metadata.txt`` names for the plugin manager; the Processing toolbox draws the SVG.

    QT_QPA_PLATFORM=offscreen /usr/bin/python3 scripts/make_icon.py [SIZE]
"""
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(size=128):
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from qgis.PyQt.QtCore import Qt
    from qgis.PyQt.QtGui import QGuiApplication, QImage, QPainter
    from qgis.PyQt.QtSvg import QSvgRenderer

    app = QGuiApplication([])  # noqa: F841 - painting needs an application
    renderer = QSvgRenderer(str(REPO / "plugin" / "icon.svg"))
    if not renderer.isValid():
        print("make_icon: plugin/icon.svg does not parse", file=sys.stderr)
        return 1
    image = QImage(size, size, QImage.Format_ARGB32)
    image.fill(Qt.transparent)
    painter = QPainter(image)
    painter.setRenderHint(QPainter.Antialiasing)
    renderer.render(painter)
    painter.end()
    out = REPO / "plugin" / "icon.png"
    if not image.save(str(out)):
        print(f"make_icon: cannot write {out}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 128))
