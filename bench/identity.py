"""The project's comparison set: renders whose every output must stay the same bit for bit
when the core is reshaped.

- ``save``: render the set with the plugin at ``--plugin`` (default ``build/qgis-plugins``) and
  write every array (view, distance, classes, skyline, mask, and the map outputs of the scenes
  that ask for them) into one ``.npz``.
- ``compare``: name every array that differs between two such files (NaN payloads compared as
  bits, so a NaN where there was a NaN is equal), and exit 1 when any does.

The set covers Jacksboro (SRTM3, geographic, from python3-matplotlib), a copy with a nodata hole
and, when ``../shared`` is there, Lefka Ori (SRTM1, geographic and warped to UTM 34N at 30 m),
at three widths, with the defaults, early exit off, crest refinement off, reads by level, a
cylindrical 360-degree panorama, one thread, and the map outputs.

Run, for example::

    /usr/bin/python3 -m bench.identity save /tmp/before.npz --plugin /path/to/old/build/qgis-plugins
    /usr/bin/python3 -m bench.identity save /tmp/after.npz
    /usr/bin/python3 -m bench.identity compare /tmp/before.npz /tmp/after.npz
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
LEFKA = REPO.parent / "shared" / "data" / "dem" / "crete_lefka_ori_srtm1" / "lefka_ori_srtm1_35.15-35.50N_23.75-24.30E.tif"
ARRAYS = ("view", "distance", "classes", "skyline", "mask", "ground", "footprint")


def _dems(folder: str, sample_data) -> dict:
    from osgeo import gdal

    gdal.UseExceptions()
    dems = {"jacksboro": sample_data.jacksboro_geotiff(os.path.join(folder, "jacksboro.tif"))}
    holed = os.path.join(folder, "jacksboro_hole.tif")
    gdal.Translate(holed, dems["jacksboro"], outputType=gdal.GDT_Float32, noData=-32768)
    dataset = gdal.Open(holed, gdal.GA_Update)
    band = dataset.GetRasterBand(1)
    heights = band.ReadAsArray()
    rows, cols = heights.shape
    heights[rows // 3: rows // 3 + 12, cols // 2 - 20: cols // 2 + 20] = -32768
    band.WriteArray(heights)
    dataset = None
    dems["jacksboro_hole"] = holed
    if LEFKA.exists():
        dems["lefka"] = str(LEFKA)
        utm = os.path.join(folder, "lefka_utm34.tif")
        gdal.Warp(utm, str(LEFKA), dstSRS="EPSG:32634", xRes=30, yRes=30, resampleAlg="bilinear")
        dems["lefka_utm"] = utm
    return dems


def _scenes(dems: dict, sample_data) -> list:
    """(name, keyword arguments of api.render) of each render in the set."""
    observer, azimuth, eye, focal = sample_data.demo_view()
    jacksboro = dict(observer=observer, observer_crs="EPSG:4326", azimuth=azimuth, observer_height=eye,
                     focal_length=focal)
    bases = {"jacksboro": jacksboro, "jacksboro_hole": jacksboro}
    if "lefka" in dems:
        bases["lefka_valley"] = dict(observer=(24.2095, 35.4045), observer_crs="EPSG:4326",
                                     target=(24.0869, 35.2977), target_crs="EPSG:4326")
        bases["lefka_summit"] = dict(observer=(24.1161, 35.2981), observer_crs="EPSG:4326", azimuth=270.0)
        bases["lefka_utm"] = dict(observer=(23.90, 35.33), observer_crs="EPSG:4326", target=(24.08, 35.29),
                                  target_crs="EPSG:4326")
    variants = {
        "default": {},
        "no_early_exit": dict(sampling={"early_exit": False}),
        "no_refine": dict(sampling={"refine_peaks": False}),
        "levels": dict(read="levels"),
        "panorama": dict(projection="cylindrical", horizontal_fov=360.0),
        "one_thread": dict(threads=1),
        "mapped": dict(outputs=("view", "distance", "classes", "ground", "footprint", "horizon")),
    }
    scenes = []
    for base, kwargs in bases.items():
        dem = dems["lefka" if base.startswith("lefka_") and base != "lefka_utm" else base]
        for width in (360, 1200, 4000):
            for variant, extra in variants.items():
                if width == 4000 and variant not in ("default", "no_refine"):
                    continue  # the largest width keeps the run short: defaults and crests only
                scenes.append((f"{base}/{width}/{variant}", dict(dem=dem, image_width=width, **kwargs, **extra)))
    return scenes


def save(path: str, plugin: str) -> int:
    """Render the set with the plugin package under `plugin` and write its arrays to `path`."""
    sys.path.insert(0, str(Path(plugin).resolve()))
    import perspective_relief as pr
    from perspective_relief import sample_data

    arrays = {}
    with tempfile.TemporaryDirectory() as folder:
        dems = _dems(folder, sample_data)
        for name, kwargs in _scenes(dems, sample_data):
            result = pr.render(**kwargs)
            for array in ARRAYS:
                value = getattr(result, array, None)
                if value is not None:
                    arrays[f"{name}/{array}"] = np.asarray(value)
            if result.horizon is not None:
                for field, value in result.horizon.items():
                    arrays[f"{name}/horizon/{field}"] = np.asarray(value)
            arrays[f"{name}/samples"] = np.asarray(result.samples)
            print(name, flush=True)
    np.savez_compressed(path, **arrays)
    print(f"{len(arrays)} arrays from {len(_scenes(dems, sample_data))} renders -> {path}")
    return 0


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype != b.dtype:
        return False
    if a.dtype.kind == "f":
        return a.tobytes() == b.tobytes()  # bits, NaN payloads included
    return np.array_equal(a, b)


def compare(first: str, second: str) -> int:
    """Name each array that differs between two saved sets; 1 when any does or one set lacks some."""
    a, b = np.load(first), np.load(second)
    names = sorted(set(a.files) | set(b.files))
    differ = [name for name in names if name not in a.files or name not in b.files or not _same(a[name], b[name])]
    for name in differ:
        print("differs:", name)
    print(f"{len(names) - len(differ)} of {len(names)} arrays identical")
    return 1 if differ else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    saving = sub.add_parser("save", help="render the set and write its arrays")
    saving.add_argument("path")
    saving.add_argument("--plugin", default=str(REPO / "build" / "qgis-plugins"),
                        help="folder holding the perspective_relief package to render with")
    comparing = sub.add_parser("compare", help="compare two saved sets")
    comparing.add_argument("first")
    comparing.add_argument("second")
    args = parser.parse_args(argv)
    if args.command == "save":
        return save(args.path, args.plugin)
    return compare(args.first, args.second)


if __name__ == "__main__":
    raise SystemExit(main())
