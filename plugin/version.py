"""The plugin's version, read from its one source: ``version=`` in ``metadata.txt``.

``metadata.txt`` lies in the plugin folder (``make plugin`` copies it there) and
at the repository's root beside ``plugin/``; ``setup.py`` reads the same line for
the wheel, whose installed distribution then carries it.
"""
import configparser
from importlib import metadata
from pathlib import Path

_HERE = Path(__file__).resolve().parent


def _version():
    for folder in (_HERE, _HERE.parent):
        path = folder / "metadata.txt"
        if path.is_file():
            config = configparser.ConfigParser(interpolation=None)
            config.read(path, encoding="utf-8")
            if config.has_option("general", "version"):
                return config["general"]["version"].strip()
    try:
        return metadata.version("perspective_relief")
    except metadata.PackageNotFoundError:
        return "unknown"


__version__ = _version()
