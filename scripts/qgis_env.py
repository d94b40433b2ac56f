"""Where the project's QGIS pieces live, the one way to call qgis_process, and
the one way to start QGIS in a Python process.

The tests and the scripts (``demo.py`` and the rest) go through :func:`run_qgis_process`, which
runs ``scripts/qgis_process``: that wrapper sets the headless environment, points
QGIS at the built plugin folder and keeps QGIS in the project's own profile.
The test fixtures and the scripts that need PyQGIS go through :func:`start_qgis`.
This module imports qgis and the plugin only inside :func:`start_qgis`.
"""
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PLUGIN_DIR = REPO / "build" / "qgis-plugins"
QGIS_PROCESS = REPO / "scripts" / "qgis_process"
QGIS_PYTHON_PLUGINS = "/usr/share/qgis/python/plugins"  # where Debian's qgis puts `processing`


def start_qgis(gui=False):
    """Start a ``QgsApplication`` (headless unless QT_QPA_PLATFORM says otherwise) with
    Processing and the perspective provider registered; returns ``(app, provider)``.

    The plugin is imported from whatever ``perspective_relief`` is first on sys.path.
    Keep the provider referenced while it is registered (the registry alone does not
    keep it alive), and end with :func:`stop_qgis`.
    """
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    if QGIS_PYTHON_PLUGINS not in sys.path:
        sys.path.append(QGIS_PYTHON_PLUGINS)
    from qgis.core import QgsApplication

    QgsApplication.setPrefixPath("/usr", True)
    app = QgsApplication([], gui)
    app.initQgis()
    from processing.core.Processing import Processing

    Processing.initialize()
    from perspective_relief.provider import PerspectiveProvider

    provider = PerspectiveProvider()
    QgsApplication.processingRegistry().addProvider(provider)
    return app, provider


def stop_qgis(app, provider):
    """Remove the provider and exit QGIS."""
    from qgis.core import QgsApplication

    QgsApplication.processingRegistry().removeProvider(provider)
    app.exitQgis()


def run_qgis_process(args, timeout=600):
    """Run ``scripts/qgis_process`` with ``args`` and return the ``subprocess.CompletedProcess``.

    ``args`` is a sequence of arguments (each converted with ``str``); no shell
    is involved, so a value such as ``OBSERVER=-84.2,36.6 [EPSG:4326]`` is one
    argument. Standard input is ``/dev/null``; stdout and stderr are captured as
    text. The return code is not checked. Raises ``subprocess.TimeoutExpired``
    after ``timeout`` seconds.
    """
    return subprocess.run(
        [str(QGIS_PROCESS), *(str(a) for a in args)],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
