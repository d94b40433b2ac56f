"""The qgis_process wrapper runs headless, with the project's profile and plugin path."""
import configparser
import json

from tests.qgis_env import QGIS_PROCESS, REPO, run_qgis_process

PROFILE_INI = REPO / "build" / "qgis-profile" / "profiles" / "default" / "QGIS" / "QGIS3.ini"


def test_wrapper_is_executable():
    assert QGIS_PROCESS.is_file()
    assert QGIS_PROCESS.stat().st_mode & 0o111


def test_version_runs_headless():
    result = run_qgis_process(["--version"], timeout=120)
    assert result.returncode == 0, result.stderr
    assert "QGIS 3." in result.stdout


def test_json_list_is_clean_json_and_profile_enables_plugin():
    result = run_qgis_process(["--json", "list"], timeout=180)
    assert result.returncode == 0, result.stderr
    listing = json.loads(result.stdout)
    assert "native" in listing["providers"]
    profile = configparser.ConfigParser(interpolation=None, strict=False)
    profile.optionxform = str
    profile.read(PROFILE_INI)
    assert profile["PythonPlugins"]["perspective_relief"] == "true"
