"""Finding the compiled core, ``perspective_relief._core``, and saying plainly why not.

The core is a CPython extension built for one Python version and one platform:
the file name says which (``_core.cpython-311-x86_64-linux-gnu.so`` is CPython
3.11 on 64-bit Linux). It is looked for

1. in this package's own folder (the plugin zip of that platform, or a wheel);
2. in another ``perspective_relief`` package on ``sys.path`` (a wheel installed
   into QGIS's Python while the plugin folder itself carries no matching core).

When neither loads, the ImportError names the builds there are, the Python
that tried them, and what to install. No qgis.
"""
from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import platform
import re
import sys
import sysconfig

PACKAGE = __name__.rsplit(".", 1)[0]
HERE = os.path.dirname(os.path.abspath(__file__))
README_SECTION = "Install in QGIS"


def describe_build(file_name: str) -> str:
    """'CPython 3.11, Linux x86_64' from a core's file name; the file name itself when unknown."""
    match = re.search(r"\.(?:cpython-|cp)(\d)(\d+)[^.]*?-?([A-Za-z0-9_\-]*)\.(so|pyd)$", file_name)
    if not match:
        return file_name
    major, minor, tag, _ = match.groups()
    tag = tag.lower()
    if "linux" in tag:
        where = f"Linux {tag.split('-')[0]}"
    elif "darwin" in tag:
        where = "macOS"
    elif "win" in tag:
        where = {"win_amd64": "Windows x64", "win32": "Windows x86", "win_arm64": "Windows ARM64"}.get(tag, tag)
    else:
        where = tag or "this platform"
    return f"CPython {major}.{minor}, {where}"


def this_python() -> str:
    """The running interpreter, as a core's build is described."""
    machine = platform.machine() or "unknown machine"
    system = {"Linux": "Linux", "Darwin": "macOS", "Windows": "Windows"}.get(platform.system(), platform.system())
    return (f"{platform.python_implementation()} {sys.version_info.major}.{sys.version_info.minor}, "
            f"{system} {machine} (a core for it ends in {sysconfig.get_config_var('EXT_SUFFIX') or '?'})")


def builds_in(folder: str) -> list[str]:
    """File names of the cores in `folder`."""
    try:
        return sorted(name for name in os.listdir(folder)
                      if name.startswith("_core.") and name.endswith((".so", ".pyd")))
    except OSError:
        return []


def _elsewhere():
    """Paths of loadable cores of other ``perspective_relief`` packages on sys.path."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    for entry in sys.path:
        folder = os.path.join(os.path.abspath(entry or os.curdir), PACKAGE)
        if os.path.normcase(folder) == os.path.normcase(HERE):
            continue
        for name in builds_in(folder):
            if name.endswith(suffixes):
                yield os.path.join(folder, name)


def load_core():
    """Import and return ``perspective_relief._core`` (see the module's text)."""
    try:
        return importlib.import_module(f"{PACKAGE}._core")
    except ImportError as error:
        own_error = error
    for path in _elsewhere():
        spec = importlib.util.spec_from_file_location(f"{PACKAGE}._core", path)
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except ImportError:
            continue
        sys.modules[f"{PACKAGE}._core"] = module
        return module
    raise ImportError(missing_core_message(own_error)) from None


def missing_core_message(error) -> str:
    """What failed, which builds there are, and what to install."""
    builds = builds_in(HERE)
    if builds:
        carried = "; ".join(f"{describe_build(name)} ({name})" for name in builds)
        have = f"This copy of Perspective Relief carries a core built for {carried}"
    else:
        have = "This copy of Perspective Relief carries no compiled core"
    return (f"Perspective Relief cannot load its compiled core ({error}). {have}, in {HERE}; "
            f"this is {this_python()}. Install the plugin zip built for this platform and Python, or install "
            "the core into this Python from a wheel built for it (python -m pip install "
            "perspective_relief-<version>-<python>-<platform>.whl; build one with "
            "`python -m pip wheel . --no-deps -w dist` in a clone of the source). "
            f"See the README, '{README_SECTION}'.")
