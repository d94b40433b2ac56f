"""The tests' names for ``scripts/qgis_env.py``, the one place that knows where the
project's QGIS pieces live and how to start QGIS or call qgis_process (the scripts
use it too, so it lives with them)."""
from scripts.qgis_env import (  # noqa: F401 - re-exported for the tests
    PLUGIN_DIR,
    QGIS_PROCESS,
    QGIS_PYTHON_PLUGINS,
    REPO,
    run_qgis_process,
    start_qgis,
    stop_qgis,
)
