"""Where the project's QGIS pieces live, and the one way to call qgis_process.

The tests and ``scripts/demo.py`` both go through :func:`run_qgis_process`, which
runs ``scripts/qgis_process``: that wrapper sets the headless environment, points
QGIS at the built plugin folder and keeps QGIS in the project's own profile.
This module imports neither qgis nor the plugin.
"""
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PLUGIN_DIR = REPO / "build" / "qgis-plugins"
QGIS_PROCESS = REPO / "scripts" / "qgis_process"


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
