"""The run-time-against-error benchmark of Perspective Relief (``bench/run.py`` runs it).

Its parts: ``scenes`` (the DEMs and views), ``strategies`` (what is compared, the targets,
the modes), ``sweeps`` (the runs and the cost growth), ``metrics`` (errors against a
reference), ``timing``, ``floor`` (the touch-once floor), ``peers`` (GRASS r.horizon,
POV-Ray), ``machine``, ``report`` (tables, CSV, summary.md) and ``plots``.
"""
import os as _os
import sys as _sys

# The built plugin, for the parts that render; appended, so that a perspective_relief
# already importable (a test's, a sanitized build's) comes first.
_PLUGIN_ROOT = _os.path.join(_os.path.dirname(_os.path.dirname(_os.path.abspath(__file__))), "build", "qgis-plugins")
if _os.path.isdir(_os.path.join(_PLUGIN_ROOT, "perspective_relief")) and _PLUGIN_ROOT not in _sys.path:
    _sys.path.append(_PLUGIN_ROOT)
