"""Shared fixtures: the built plugin on sys.path, a headless QGIS, sample and shared DEMs.

The tests import ``perspective_relief`` from ``build/qgis-plugins`` (laid out by
``make plugin``), so they test what ships, C++ core included. The environment
variable ``PERSPECTIVE_PLUGIN_DIR`` points them at another laid-out plugin
folder instead (the folder that holds ``perspective_relief/``): ``make
test-sanitize`` sets it to ``build/sanitize/qgis-plugins``.
"""
import importlib.util
import os
import sys
from pathlib import Path

import pytest

from tests.qgis_env import PLUGIN_DIR as DEFAULT_PLUGIN_DIR
from tests.qgis_env import REPO, start_qgis, stop_qgis
from tests.rasters import write_geotiff


# The folder holding the laid-out perspective_relief/ that the tests import;
# a relative PERSPECTIVE_PLUGIN_DIR is taken from the repository root.
_PLUGIN_DIR_SETTING = os.environ.get("PERSPECTIVE_PLUGIN_DIR", "").strip()
PLUGIN_DIR = (REPO / _PLUGIN_DIR_SETTING if _PLUGIN_DIR_SETTING else DEFAULT_PLUGIN_DIR).resolve()

sys.path.insert(0, str(PLUGIN_DIR))


def pytest_configure(config):
    """Stop at once, with the remedy, when the plugin has not been laid out.

    Also checks that ``perspective_relief`` really comes from ``PLUGIN_DIR``, so
    that a run meant for one build can never test another.
    """
    package = PLUGIN_DIR / "perspective_relief"
    cores = sorted(package.glob("_core*.so"))
    if not cores:
        remedy = "run `make plugin` first" if PLUGIN_DIR == DEFAULT_PLUGIN_DIR.resolve() else "lay it out first"
        pytest.exit(f"{package} has no _core*.so: {remedy}", returncode=pytest.ExitCode.USAGE_ERROR)
    # A core built with AddressSanitizer needs its runtime loaded first; without it
    # the import would end the process with no word of why.
    if b"libasan.so" in cores[0].read_bytes() and "libasan" not in os.environ.get("LD_PRELOAD", ""):
        pytest.exit(
            f"{cores[0]} is built with AddressSanitizer: run it with `make test-sanitize` (it preloads the runtime)",
            returncode=pytest.ExitCode.USAGE_ERROR,
        )
    spec = importlib.util.find_spec("perspective_relief")  # locates the package without importing it
    if spec is None or spec.origin is None or Path(spec.origin).resolve().parent != package:
        pytest.exit(
            f"perspective_relief would be imported from {spec and spec.origin}, not from {package}",
            returncode=pytest.ExitCode.USAGE_ERROR,
        )


def pytest_report_header(config):
    return f"perspective_relief plugin folder: {PLUGIN_DIR}"


@pytest.fixture(scope="session")
def qgis_app(tmp_path_factory):
    """A headless ``QgsApplication`` with Processing and the perspective provider registered.

    The environment points at temporary folders, so the user's QGIS profile is
    never touched. The provider is held for the whole session (the registry
    alone does not keep it alive) and removed at the end, before ``exitQgis``.
    """
    runtime_dir = tmp_path_factory.mktemp("xdg-runtime")
    runtime_dir.chmod(0o700)
    os.environ["QT_QPA_PLATFORM"] = "offscreen"
    os.environ["XDG_RUNTIME_DIR"] = str(runtime_dir)
    os.environ["QGIS_CUSTOM_CONFIG_PATH"] = str(tmp_path_factory.mktemp("qgis-profile"))
    app, provider = start_qgis()
    try:
        yield app
    finally:
        stop_qgis(app, provider)


@pytest.fixture(scope="session")
def jacksboro_tif(tmp_path_factory):
    """Path of matplotlib's Jacksboro SRTM3 sample converted once to a GeoTIFF (EPSG:4326)."""
    from perspective_relief.sample_data import jacksboro_geotiff

    folder = tmp_path_factory.mktemp("jacksboro")
    return Path(jacksboro_geotiff(folder / "jacksboro_srtm3.tif"))


@pytest.fixture(scope="session")
def shared_dem_dir():
    """The shared real DEMs, ``<repo>/../shared/data/dem``; the test is skipped when absent."""
    path = (REPO.parent / "shared" / "data" / "dem").resolve()
    if not path.is_dir():
        pytest.skip(f"shared DEM folder {path} is not there")
    return path


@pytest.fixture
def geotiff_writer():
    """The :func:`tests.rasters.write_geotiff` helper, as a fixture."""
    return write_geotiff
