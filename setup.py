"""Build the ``perspective_relief`` package and its C++ core, ``perspective_relief._core``.

The package sources live in ``plugin/`` (the QGIS plugin folder) and the core in
``native/``. The core's sources and flags come from ``native/build.cfg`` and the
version from ``metadata.txt`` (the plugin's), so that each is written once. Build
in place with Debian's interpreter, the one QGIS runs::

    /usr/bin/python3 setup.py build_ext --inplace
"""
import configparser
import glob
from pathlib import Path

from pybind11.setup_helpers import Pybind11Extension, build_ext
from setuptools import setup

ROOT = Path(__file__).resolve().parent


def _read(name, section):
    """Section ``section`` of the ini-style file ``name`` beside this script."""
    config = configparser.ConfigParser(interpolation=None)
    with open(ROOT / name, encoding="utf-8") as f:
        config.read_file(f)
    return config[section]


build = _read("native/build.cfg", "core")
core = Pybind11Extension(
    "perspective_relief._core",
    sorted(glob.glob(build["sources"])) + build["bindings"].split(),
    include_dirs=build["include_dirs"].split(),
    cxx_std=int(build["std"].removeprefix("c++")),
    extra_compile_args=build["optimize"].split() + build["warnings"].split(),
    extra_link_args=["-pthread"],
)

setup(
    name="perspective_relief",
    version=_read("metadata.txt", "general")["version"],
    description="Perspective relief images of a DEM as a camera would photograph them",
    package_dir={"perspective_relief": "plugin"},
    packages=["perspective_relief", "perspective_relief.algorithms"],
    package_data={"perspective_relief": ["*.pyi", "models/*.model3", "icon.svg", "icon.png"]},
    license="GPL-2.0-or-later",
    ext_modules=[core],
    cmdclass={"build_ext": build_ext},
    python_requires=">=3.9",
)
