"""How ``processing.run("perspective:render")`` splits its time at 4000 x 2667 in a warm QGIS
session (read, core, write, QGIS), and what the GeoTIFF codecs cost to write the three outputs.

Lefka Ori SRTM1 from the 2211 m summit, looking west over 15 km. A warm-up, then the median of
the timed runs. The QGIS share is processing.run's wall time less the same render and save
timed through the Python API in the same process. Writes ``bench/results/fine/qgis_split.md``.
"""
from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "build", "qgis-plugins"))

from bench import scenes  # noqa: E402
from tests.qgis_env import start_qgis, stop_qgis  # noqa: E402

RUNS = 9
SUMMIT = (24.1161, 35.2981)
# label: (creation options, the float distance's predictor); byte bands take none, as write_geotiff
# writes them.
CODECS = {
    "ZSTD level 1, horizontal predictor (the default)": (["COMPRESS=ZSTD", "ZSTD_LEVEL=1"], "2"),
    "ZSTD level 1, floating-point predictor": (["COMPRESS=ZSTD", "ZSTD_LEVEL=1"], "3"),
    "ZSTD level 1, no predictor": (["COMPRESS=ZSTD", "ZSTD_LEVEL=1"], None),
    "DEFLATE level 1, horizontal predictor": (["COMPRESS=DEFLATE", "ZLEVEL=1"], "2"),
    "DEFLATE level 1, floating-point predictor": (["COMPRESS=DEFLATE", "ZLEVEL=1"], "3"),
    "LZW, horizontal predictor": (["COMPRESS=LZW"], "2"),
    "DEFLATE level 6 (GDAL's default level), horizontal predictor": (["COMPRESS=DEFLATE"], "2"),
    "none": ([], None),
}


def main() -> int:
    dem = scenes.lefka_ori_path()
    if dem is None:
        raise SystemExit("the Lefka Ori DEM (../shared/data/dem) is not there")
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    runtime = tempfile.mkdtemp(prefix="xdg-")
    os.chmod(runtime, 0o700)
    os.environ.setdefault("XDG_RUNTIME_DIR", runtime)
    os.environ.setdefault("QGIS_CUSTOM_CONFIG_PATH", tempfile.mkdtemp(prefix="qgis-profile-"))
    app, provider = start_qgis()
    import numpy as np
    import processing
    from osgeo import gdal

    from perspective_relief import api, raster_io

    folder = tempfile.mkdtemp(prefix="perspective-split-")
    parameters = {"DEM": dem, "OBSERVER": f"{SUMMIT[0]},{SUMMIT[1]} [EPSG:4326]", "AZIMUTH": 270.0,
                  "IMAGE_WIDTH": 4000, "MAX_DISTANCE": 15000.0}
    outputs = {name: os.path.join(folder, f"{name}.tif") for name in ("view", "distance", "classes")}

    def measure(compression):
        """processing.run's median wall, the median parts of the API render and save timed next to it,
        and the outputs' MB, with PERSPECTIVE_COMPRESSION=`compression`."""
        os.environ["PERSPECTIVE_COMPRESSION"] = compression
        walls, api_parts = [], []
        for run in range(RUNS + 1):
            for path in outputs.values():
                for suffix in ("", ".aux.xml", ".qml"):
                    if os.path.exists(path + suffix):
                        os.remove(path + suffix)
            started = time.perf_counter()
            processing.run("perspective:render", dict(parameters, OUTPUT_VIEW=outputs["view"],
                                                      OUTPUT_DISTANCE=outputs["distance"],
                                                      OUTPUT_CLASSES=outputs["classes"]))
            wall = time.perf_counter() - started
            started = time.perf_counter()
            result = api.render(dem, SUMMIT, observer_crs="EPSG:4326", azimuth=270.0, image_width=4000,
                                max_distance=15000.0)
            rendered = time.perf_counter() - started
            started = time.perf_counter()
            api.save(result, **{name: path.replace(".tif", "_api.tif") for name, path in outputs.items()})
            saved = time.perf_counter() - started
            if run:
                walls.append(wall)
                api_parts.append(dict(read=result.timings["read"], core=result.timings["core"],
                                      other=rendered - result.timings["read"] - result.timings["core"],
                                      write=saved, render=rendered, ratio=wall / result.timings["core"]))
        del os.environ["PERSPECTIVE_COMPRESSION"]
        part = {key: statistics.median(p[key] for p in api_parts) for key in api_parts[0]}
        size = sum(os.path.getsize(path) for path in outputs.values()) / 2 ** 20
        return statistics.median(walls), part, size, result

    uncompressed_wall, uncompressed, uncompressed_mb, _ = measure("none")
    wall, part, size_mb, result = measure("zstd")
    qgis = wall - part["render"] - part["write"]

    codec_rows = []
    arrays = {"view": result.view, "distance": result.distance, "classes": result.classes}
    for label, (options, predictor) in CODECS.items():
        # compression workers for the float band alone, as write_geotiff (raster_io.write_options)
        threads = [f"NUM_THREADS={raster_io.compression_threads()}"] if options else []
        times, size, read_times = [], 0, []
        for _ in range(3):
            started = time.perf_counter()
            size = 0
            for name, array in arrays.items():
                path = os.path.join(folder, f"codec_{name}.tif")
                extra = [f"PREDICTOR={predictor}"] if array.dtype == np.float32 and predictor else []
                driver = gdal.GetDriverByName("GTiff")
                dataset = driver.Create(path, array.shape[1], array.shape[0], 1,
                                        gdal.GDT_Float32 if array.dtype == np.float32 else gdal.GDT_Byte,
                                        ["TILED=YES"] + (threads if array.dtype == np.float32 else [])
                                        + options + extra)
                dataset.GetRasterBand(1).WriteArray(array)
                dataset = None
                size += os.path.getsize(path)
            times.append(time.perf_counter() - started)
            started = time.perf_counter()
            for name in arrays:
                gdal.Open(os.path.join(folder, f"codec_{name}.tif")).ReadAsArray()
            read_times.append(time.perf_counter() - started)
        codec_rows.append((label, statistics.median(times), statistics.median(read_times), size / 2 ** 20))

    stop_qgis(app, provider)
    lines = ["# processing.run at 4000 x 2667 in a warm QGIS session", "",
             f"Lefka Ori SRTM1, 2211 m summit looking west, 15 km; median of {RUNS} runs after a warm-up.", "",
             "| part | s | share |", "|---|---|---|"]
    for name, value in (("read (DEM window and hillshade)", part["read"]), ("core", part["core"]),
                        ("rest of render (metadata, coverage)", part["other"]),
                        ("write (three GeoTIFFs, styles)", part["write"]), ("QGIS (processing.run less the above)", qgis)):
        lines.append(f"| {name} | {value:.3f} | {100 * value / wall:.0f} % |")
    lines += [f"| processing.run | {wall:.3f} | 100 % |", "",
              f"processing.run / core: {part['ratio']:.1f} (target <= 3; the median of the runs' ratios, "
              "each run's processing.run against the core of the API render timed next to it); the three "
              f"files {size_mb:.1f} MB.", "",
              f"With PERSPECTIVE_COMPRESSION=none: processing.run {uncompressed_wall:.3f} s, the write "
              f"{uncompressed['write']:.3f} s, the core {uncompressed['core']:.3f} s; the three files "
              f"{uncompressed_mb:.1f} MB, which the system writes back to disk while the next renders run.", "",
              "Writing the three outputs (view, distance, classes) with each codec, four compression workers a core "
              "for the float distance as write_geotiff, and reading "
              "them back (one core); the predictor is the float distance's:", "",
              "| codec | write s | read s | MB |", "|---|---|---|---|"]
    lines += [f"| {label} | {seconds:.3f} | {reading:.3f} | {megabytes:.1f} |"
              for label, seconds, reading, megabytes in codec_rows]
    out = os.path.join(REPO, "bench", "results", "fine")
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "qgis_split.md"), "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
