"""The plugin as it installs: the core as a wheel, the message when no core fits,
the licence, the metadata and the icon.

The wheel is built with Debian's pip (``pip wheel . --no-deps --no-build-isolation``:
PEP 668 forbids installing into the system Python, not building) and installed
into a venv made with ``--system-site-packages``, so that GDAL, numpy and pyproj
come from Debian as they do in QGIS.
"""
import configparser
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.qgis_env import PLUGIN_DIR, REPO

PYTHON = "/usr/bin/python3"
PACKAGE = PLUGIN_DIR / "perspective_relief"
RENDER_SCRIPT = """
import sys
import numpy as np
from osgeo import gdal, osr
import perspective_relief as pr
path = sys.argv[1]
z = np.fromfunction(lambda r, c: 100.0 + 30.0 * np.sin(c / 9.0) + 2.0 * r, (120, 120)).astype(np.float32)
dataset = gdal.GetDriverByName("GTiff").Create(path, 120, 120, 1, gdal.GDT_Float32)
dataset.SetGeoTransform((500000.0, 30.0, 0.0, 4400000.0, 0.0, -30.0))
srs = osr.SpatialReference()
srs.ImportFromEPSG(32635)
dataset.SetProjection(srs.ExportToWkt())
dataset.GetRasterBand(1).WriteArray(z)
dataset = None
result = pr.render(path, (501800.0, 4398500.0), azimuth=0.0, image_width=90)
print(pr.__file__)
print(pr._core.__file__)
print(result.view.shape, int((result.view >= 16).sum()))
"""


def run(arguments, **kwargs):
    return subprocess.run(arguments, capture_output=True, text=True, timeout=600, check=False, **kwargs)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    folder = tmp_path_factory.mktemp("wheel")
    built = run([PYTHON, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation", "-w", str(folder)],
                cwd=REPO)
    assert built.returncode == 0, built.stdout + built.stderr
    wheels = sorted(folder.glob("perspective_relief-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def venv(tmp_path_factory, wheel):
    folder = tmp_path_factory.mktemp("venv") / "env"
    made = run([PYTHON, "-m", "venv", "--system-site-packages", "--without-pip", str(folder)])
    assert made.returncode == 0, made.stderr
    python = folder / "bin" / "python"
    installed = run([str(python), "-m", "pip", "install", "--no-deps", "--no-index", str(wheel)])
    assert installed.returncode == 0, installed.stdout + installed.stderr
    return python


def test_the_wheel_is_tagged_for_this_python_and_holds_the_core(wheel):
    import zipfile

    tag = f"cp{sys.version_info.major}{sys.version_info.minor}"
    assert f"-{tag}-{tag}-" in wheel.name, wheel.name
    names = zipfile.ZipFile(wheel).namelist()
    assert any(name.startswith("perspective_relief/_core.") and name.endswith(".so") for name in names)
    assert "perspective_relief/models/render_with_hillshade.model3" in names


def test_the_installed_wheel_renders_without_the_plugin_folder(venv, tmp_path):
    result = run([str(venv), "-c", RENDER_SCRIPT, str(tmp_path / "dem.tif")], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    package, core, summary = result.stdout.strip().splitlines()
    site = str(venv.parent.parent / "lib")
    assert package.startswith(site) and core.startswith(site), (package, core)
    assert summary.startswith("(60, 90)") and int(summary.split()[-1]) > 0


def test_a_plugin_folder_without_its_core_finds_the_wheels(venv, tmp_path):
    """The plugin zip of another platform, in a QGIS whose Python has the wheel: the core comes from the wheel."""
    plugin = tmp_path / "plugins" / "perspective_relief"
    shutil.copytree(PACKAGE, plugin, ignore=shutil.ignore_patterns("_core*", "__pycache__"))
    script = f"import sys; sys.path.insert(0, {str(plugin.parent)!r})\n" + RENDER_SCRIPT
    result = run([str(venv), "-c", script, str(tmp_path / "dem.tif")], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    package, core, _ = result.stdout.strip().splitlines()
    assert package.startswith(str(plugin)), package
    assert core.startswith(str(venv.parent.parent / "lib")), core


def test_a_core_for_another_python_is_named_with_what_to_install(tmp_path):
    plugin = tmp_path / "plugins" / "perspective_relief"
    shutil.copytree(PACKAGE, plugin, ignore=shutil.ignore_patterns("_core*", "__pycache__"))
    (plugin / "_core.cp312-win_amd64.pyd").write_bytes(b"MZ")
    result = run([PYTHON, "-c", f"import sys; sys.path.insert(0, {str(plugin.parent)!r}); import perspective_relief"],
                 cwd=tmp_path)
    assert result.returncode != 0
    message = result.stderr.strip().splitlines()[-1]
    assert "circular import" not in message
    assert "built for CPython 3.12, Windows x64 (_core.cp312-win_amd64.pyd)" in message, message
    assert f"this is CPython {sys.version_info.major}.{sys.version_info.minor}, Linux" in message, message
    assert "pip install" in message and "plugin zip built for this platform" in message


def test_the_laid_out_plugin_says_what_its_core_was_built_for():
    text = (PACKAGE / "core_build.txt").read_text()
    assert f"CPython {sys.version_info.major}.{sys.version_info.minor}, Linux x86_64" in text
    assert "pip install" in text


def test_licence_metadata_and_icon():
    licence = (REPO / "LICENSE").read_text()
    assert "either version 2 of the License, or" in licence and "GNU GENERAL PUBLIC LICENSE" in licence
    assert (PACKAGE / "LICENSE").is_file()
    metadata = configparser.ConfigParser(interpolation=None)
    metadata.read(PACKAGE / "metadata.txt")
    general = metadata["general"]
    assert "example.org" not in (PACKAGE / "metadata.txt").read_text()
    for key in ("tracker", "repository", "homepage"):
        assert key not in general or general[key].startswith("https://"), key
    icon = PACKAGE / general["icon"]
    from PIL import Image

    with Image.open(icon) as image:
        assert image.format == "PNG" and min(image.size) >= 64
        colors = image.convert("RGB").getcolors(1 << 16)
        assert colors is None or len(colors) > 20  # a drawing, not a blank square
    assert (PACKAGE / "icon.svg").is_file()


def test_the_toolbox_and_the_plugin_manager_show_the_icon(qgis_app):
    from qgis.core import QgsApplication

    provider = QgsApplication.processingRegistry().providerById("perspective")
    assert Path(provider.svgIconPath()) == PACKAGE / "icon.svg"
    icon = provider.icon()
    assert not icon.isNull()
    image = icon.pixmap(32, 32).toImage()
    assert len({image.pixel(x, y) for x in range(32) for y in range(32)}) > 10
