"""Perspective Relief: a DEM rendered as a camera would photograph it from an observer.

As a Python package it offers the engine, with or without QGIS::

    import perspective_relief
    result = perspective_relief.render("dem.tif", (x, y), target=(tx, ty))
    perspective_relief.save(result, view="view.tif", distance="distance.tif")

As a QGIS plugin, ``classFactory`` adds the Processing provider ``perspective``.
"""
from ._native import load_core

_core = load_core()  # before the API imports it: a core that does not load says which one this is, and why

from .api import (  # noqa: E402
    Camera, Cancelled, ParameterError, RenderResult, __version__, render, save, write_styles,
)
from .batch import SchedulerLost, render_many  # noqa: E402

__all__ = ["Camera", "Cancelled", "ParameterError", "RenderResult", "SchedulerLost", "__version__", "render",
           "render_many", "save", "write_styles", "classFactory"]


def classFactory(iface):  # noqa: N802 - the name QGIS looks for
    """QGIS plugin entry point."""
    from .qgis_plugin import PerspectiveReliefPlugin

    return PerspectiveReliefPlugin(iface)
