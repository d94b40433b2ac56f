"""Write ``core_build.txt`` into a laid-out plugin folder: which Python and platform
its compiled core was built for, and what to install elsewhere. Run by ``make plugin``::

    /usr/bin/python3 scripts/core_build.py build/qgis-plugins/perspective_relief
"""
import importlib.util
import platform
import sys
from pathlib import Path


def main(folder):
    folder = Path(folder)
    spec = importlib.util.spec_from_file_location("perspective_relief_native", folder / "_native.py")
    native = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(native)
    builds = native.builds_in(str(folder))
    if not builds:
        print(f"core_build: no compiled core in {folder}", file=sys.stderr)
        return 1
    libc = " ".join(platform.libc_ver()).strip()
    lines = [f"This plugin's compiled core ({name}) is built for {native.describe_build(name)}"
             + (f", {libc} or newer" if libc and "Linux" in native.describe_build(name) else "") + "."
             for name in builds]
    lines += ["It loads only in a QGIS whose Python is that version on that platform (Debian 12's QGIS 3.22",
              "runs CPython 3.11 on Linux). For another one, install the plugin zip built for it, or install",
              "the core into QGIS's Python from a wheel (python -m pip install perspective_relief-*.whl):",
              "see the README, 'Install in QGIS'."]
    (folder / "core_build.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines[:len(builds)]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
