"""Build the ``perspective_relief`` package and its C++ core, ``perspective_relief._core``.

The package sources live in ``plugin/`` (the QGIS plugin folder) and the core in
``native/``. Build in place with Debian's interpreter, the one QGIS runs::

    /usr/bin/python3 setup.py build_ext --inplace
"""
import glob

from pybind11.setup_helpers import Pybind11Extension, build_ext
from setuptools import setup

core = Pybind11Extension(
    "perspective_relief._core",
    sorted(glob.glob("native/src/*.cpp")) + ["native/bindings/module.cpp"],
    include_dirs=["native/include"],
    cxx_std=17,
    # Python's own compile flags carry -fwrapv (signed overflow wraps), which costs the core's loops
    # about 4 % more instructions (callgrind); the core has no signed overflow, as UBSan checks in
    # `make test-sanitize`, so -fno-wrapv (given later, so it wins) gives that back.
    extra_compile_args=["-O3", "-fno-wrapv", "-Wall", "-Wextra"],
    extra_link_args=["-pthread"],
)

setup(
    name="perspective_relief",
    version="0.1.0",
    description="Perspective relief images of a DEM as a camera would photograph them",
    package_dir={"perspective_relief": "plugin"},
    packages=["perspective_relief", "perspective_relief.algorithms"],
    package_data={"perspective_relief": ["*.pyi", "models/*.model3", "icon.svg", "icon.png"]},
    license="GPL-2.0-or-later",
    ext_modules=[core],
    cmdclass={"build_ext": build_ext},
    python_requires=">=3.9",
)
