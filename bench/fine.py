"""Fine-DEM sweep: Lefka Ori resampled (cubic) from SRTM1 to 10, 5 and 1.9 m, as tiled GeoTIFFs
without and with ``gdaladdo -r average`` overviews, against the 30 m DEM, at reaches of 5 to 50 km.

The DEMs are generated into ``$PERSPECTIVE_FINE_DEMS`` (default ``/tmp/perspective_fine_dems``)
the first time and reused; they are never written into the repository (the 1.9 m one is
26 000 x 20 000 cells, about 2 GB). Each configuration runs in a subprocess of its own, so
that its peak RSS is its own: a warm-up, then the median of the timed runs.

Writes ``bench/results/fine/`` (fine.csv, fine.md, fine.png): wall, read (with the
hillshade), core, cells read and peak RSS per DEM and reach; the ratios the targets
name; the error of reading by levels against the exhaustive full-resolution reference, at
the default level rule and with coarser levels read sooner (``lod_pixels`` 1.5, 2 and 3, run
time against error); and the log-log slopes of render time against cell size and against reach.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "build", "qgis-plugins"))

from bench import scenes  # noqa: E402
from perspective_relief import api  # noqa: E402  (the exhaustive reference's sampling)

FOLDER = os.environ.get("PERSPECTIVE_FINE_DEMS", "/tmp/perspective_fine_dems")
OUT = os.path.join(REPO, "bench", "results", "fine")
CELLS = (30.0, 10.0, 5.0, 1.9)
SUMMIT = (24.1161, 35.2981)        # 2211 m; north-north-east over the range to the coast (27 km)
OMALOS = (23.90, 35.33)            # the plateau, 1066 m, looking 100 deg at the range over its near ridge
EAST_END = (24.23, 35.27)          # by the DEM's east end, looking west along the island (the view reaches 42 km)
VIEW = dict(observer_crs="EPSG:4326", image_width=1200, observer_height=1.5)
REACHES = (5000.0, 15000.0, 25000.0, 35000.0, 50000.0)
SOONER = (1.5, 2.0, 3.0)           # lod_pixels of the "coarser levels sooner" runs (the default is 1)
SUPERSAMPLE = 4                    # the pixel-mean reference's image is this many times as wide and high

# A configuration's process: loads the libraries with a 1 km render of its view, renders the view
# once to warm up, then once per "run" line on stdin (printing its times), and at "end" prints its
# facts and exits; so that the configurations of a group run in alternated rounds (the ratios the
# targets name are then taken round by round, as the machine's speed drifts).
CHILD = r"""
import json, sys, time
sys.path.insert(0, {plugins!r})
from perspective_relief import api
kwargs = json.loads({kwargs!r})


def status(key):  # kB -> MB; VmHWM starts afresh at exec (getrusage's ru_maxrss starts at the parent's RSS)
    with open("/proc/self/status") as handle:
        return next(int(line.split()[1]) / 1024.0 for line in handle if line.startswith(key + ":"))


# The libraries and the process, loaded by a 1 km render of the same view; then the peak starts afresh
# (clear_refs 5), so that what the renders add is measured against what they hold.
api.render(**dict(kwargs, max_distance=1000.0))
base_mb = status("VmRSS")
with open("/proc/self/clear_refs", "w") as handle:
    handle.write("5")
result = api.render(**kwargs)
print("ready", flush=True)
for line in sys.stdin:
    if line.strip() != "run":
        break
    result = None  # the last render's outputs are let go first: the peak is one render's
    started = time.perf_counter()
    result = api.render(**kwargs)
    wall = time.perf_counter() - started
    print(json.dumps(dict(wall=wall, read=result.timings["read"] + result.timings.get("shade", 0.0),
                          core=result.timings["core"])), flush=True)
out = dict(cells=result.cells_read, levels=result.levels, read_levels=len(result.read_levels),
           rss_mb=status("VmHWM"), base_mb=base_mb,
           outputs_mb=sum(a.nbytes for a in (result.view, result.distance, result.classes, result.mask)
                          if a is not None) / 2 ** 20)
if {save!r}:
    import numpy
    numpy.savez_compressed({save!r}, view=result.view, classes=result.classes, distance=result.distance,
                           skyline=result.skyline)
print(json.dumps(out), flush=True)
"""


# The 5 m DEM with microrelief added, with overviews: DEMs with detail below the 30 m they are resampled
# from, as a LiDAR terrain model has, for the error of reading coarser levels sooner. Value noise of
# wavelengths 10, 20 and 40 m (a standard normal value every half wavelength, cubic B-spline between),
# each octave's RMS proportional to its wavelength^0.8 (a fractal surface of Hurst exponent 0.8), the
# three summing to RELIEF metres RMS; none within 200 m of the summit observer, full from 600 m
# (a viewpoint is chosen clear of the rocks at its feet, which would otherwise fill the view).
RELIEF = {"relief2": 2.0, "relief6": 6.0}
RELIEF_WAVELENGTHS = (10.0, 20.0, 40.0)
RELIEF_HURST = 0.8
RELIEF_CLEAR = (200.0, 600.0)


def dem_paths(cell: float) -> dict:
    tag = f"{cell:g}".replace(".", "p")
    paths = {"plain": os.path.join(FOLDER, f"lefka_{tag}m.tif"), "overviews": os.path.join(FOLDER, f"lefka_{tag}m_ovr.tif")}
    if cell == 5.0:
        paths.update({kind: os.path.join(FOLDER, f"lefka_{tag}m_{kind}_ovr.tif") for kind in RELIEF})
    if cell in (30.0, 5.0):
        paths["zstd"] = os.path.join(FOLDER, f"lefka_{tag}m_zstd_cog.tif")
    return paths


# The 30 m and 5 m DEMs also as cloud-optimised GeoTIFFs compressed with ZSTD and the horizontal
# predictor (average overviews): GDAL decodes a window of the 5 m DEM so in 4.8 ns a cell, against 17 with
# DEFLATE and the floating-point predictor, and the summit view's read took 0.64 times as long, for a file
# a fifth larger: what a DEM costs to read by how it is stored.
ZSTD_COG = ["COMPRESS=ZSTD", "PREDICTOR=STANDARD", "RESAMPLING=AVERAGE", "BLOCKSIZE=256", "BIGTIFF=YES",
            "NUM_THREADS=ALL_CPUS"]


def file_label(kind: str) -> str:
    """How a DEM file of `kind` is named in the tables."""
    if kind == "zstd":
        return "COG, ZSTD, horizontal predictor"
    if kind == "hillshade":
        return "overviews, HILLSHADE given (Byte, average overviews)"
    return f"overviews, {RELIEF[kind]:g} m microrelief" if kind in RELIEF else kind


def _spline_weights(count: int, factor: int):
    """The cubic B-spline over a lattice of a node every `factor` cells, its node j at (j - 1) factor
    cells from the grid's first edge (one node of margin before it): for each of `count` cells, whose
    centre lies at lattice coordinate (i + 0.5) / factor + 1, the first of the four nodes around it and
    their four weights, which sum to 1: (first nodes, weights count x 4)."""
    import numpy as np

    x = (np.arange(count) + 0.5) / factor + 1.0
    first = np.floor(x).astype(np.int64) - 1
    t = (x - np.floor(x))[:, None]
    weights = np.hstack([(1 - t) ** 3, 3 * t ** 3 - 6 * t ** 2 + 4, -3 * t ** 3 + 3 * t ** 2 + 3 * t + 1, t ** 3]) / 6
    return first, weights.astype(np.float32)


def generate_relief(kind: str, log=print) -> None:
    """The 5 m DEM with microrelief of RELIEF[kind] m RMS (add_microrelief), once."""
    paths = dem_paths(5.0)
    if not os.path.exists(paths[kind]):
        started = time.perf_counter()
        add_microrelief(paths["plain"], paths[kind], RELIEF[kind], SUMMIT)
        log(f"  generated {paths[kind]} ({time.perf_counter() - started:.0f} s)")


def add_microrelief(source_path: str, target_path: str, rms: float, observer, seed: int = 20261224) -> None:
    """`source_path` plus microrelief of `rms` metres RMS (see RELIEF), none within RELIEF_CLEAR[0] of
    `observer` (lon, lat) and all from RELIEF_CLEAR[1] (smoothstep between), nodata kept, written to
    `target_path` a strip of rows at a time (tiled DEFLATE Float32) with average overviews. Seeded."""
    import numpy as np
    from osgeo import gdal
    from pyproj import Transformer

    source = gdal.Open(source_path)
    band = source.GetRasterBand(1)
    rows, cols, nodata = source.RasterYSize, source.RasterXSize, band.GetNoDataValue()
    g = source.GetGeoTransform()
    ox, oy = Transformer.from_crs("EPSG:4326", source.GetProjection(), always_xy=True).transform(*observer)
    rng = np.random.default_rng(seed)
    octaves = []  # (lattice, column and row weights, the octave's scale)
    amplitude = np.array([lam ** RELIEF_HURST for lam in RELIEF_WAVELENGTHS])
    amplitude *= rms / math.sqrt((amplitude ** 2).sum())
    for lam, a in zip(RELIEF_WAVELENGTHS, amplitude):
        factor = max(1, int(round(lam / 2 / abs(g[1]))))
        col_first, col_w = _spline_weights(cols, factor)
        row_first, row_w = _spline_weights(rows, factor)
        lattice = rng.standard_normal((rows // factor + 4, cols // factor + 4)).astype(np.float32)
        # B-spline value noise has variance sum(w^2) per axis, averaged here over the cells.
        scale = a / math.sqrt(float((col_w ** 2).sum(axis=1).mean() * (row_w ** 2).sum(axis=1).mean()))
        octaves.append((lattice, col_first, col_w, row_first, row_w, np.float32(scale)))
    target = gdal.GetDriverByName("GTiff").Create(
        target_path + ".tmp.tif", cols, rows, 1, gdal.GDT_Float32,
        ["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=YES", "NUM_THREADS=ALL_CPUS"])
    target.SetGeoTransform(g)
    target.SetProjection(source.GetProjection())
    out = target.GetRasterBand(1)
    if nodata is not None:
        out.SetNoDataValue(nodata)
    xs = g[0] + (np.arange(cols) + 0.5) * g[1] - ox
    for top in range(0, rows, 1024):
        count = min(1024, rows - top)
        z = band.ReadAsArray(0, top, cols, count).astype(np.float32)
        noise = np.zeros_like(z)
        for lattice, col_first, col_w, row_first, row_w, scale in octaves:
            r0 = int(row_first[top])
            part = lattice[r0:int(row_first[top + count - 1]) + 4]
            along = sum(part[:, col_first + k] * col_w[:, k] for k in range(4))  # lattice rows x cells
            index = row_first[top:top + count] - r0
            noise += scale * sum(along[index + k] * row_w[top:top + count, k, None] for k in range(4))
        ys = g[3] + (top + np.arange(count) + 0.5) * g[5] - oy
        u = np.clip((np.hypot(xs[None, :], ys[:, None]) - RELIEF_CLEAR[0]) / (RELIEF_CLEAR[1] - RELIEF_CLEAR[0]), 0, 1)
        noise *= (u * u * (3 - 2 * u)).astype(np.float32)
        out.WriteArray(z + noise if nodata is None else np.where(z == nodata, np.float32(nodata), z + noise), 0, top)
    target = None
    _build_overviews(target_path + ".tmp.tif")
    os.replace(target_path + ".tmp.tif", target_path)


def _build_overviews(path: str) -> None:
    """Average overviews of 2 to 64 in `path`, DEFLATE-compressed with the floating-point predictor, on
    every core; GDAL's configuration as it was before, after."""
    from osgeo import gdal

    options = {"COMPRESS_OVERVIEW": "DEFLATE", "PREDICTOR_OVERVIEW": "3", "GDAL_NUM_THREADS": "ALL_CPUS"}
    before = {key: gdal.GetConfigOption(key) for key in options}
    try:
        for key, value in options.items():
            gdal.SetConfigOption(key, value)
        dataset = gdal.Open(path, gdal.GA_Update)
        dataset.BuildOverviews("AVERAGE", [2, 4, 8, 16, 32, 64])
        dataset = None
    finally:
        for key, value in before.items():
            gdal.SetConfigOption(key, value)


def generate(log=print) -> None:
    """The DEMs of CELLS, each tiled and DEFLATE-compressed, and a copy with average overviews."""
    from osgeo import gdal

    source = scenes.lefka_ori_path()
    if source is None:
        raise SystemExit("the Lefka Ori DEM (../shared/data/dem) is not there")
    os.makedirs(FOLDER, exist_ok=True)
    for cell in CELLS:
        paths = dem_paths(cell)
        if not os.path.exists(paths["plain"]):
            started = time.perf_counter()
            method = "average" if cell >= 30.0 else "cubic"
            gdal.Warp(paths["plain"] + ".tmp.tif", source, dstSRS=scenes.UTM_35N, xRes=cell, yRes=cell,
                      resampleAlg=method, targetAlignedPixels=True, outputType=gdal.GDT_Float32, multithread=True,
                      warpOptions=["NUM_THREADS=ALL_CPUS"],
                      creationOptions=["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=YES",
                                       "NUM_THREADS=ALL_CPUS"])
            os.replace(paths["plain"] + ".tmp.tif", paths["plain"])
            log(f"  generated {paths['plain']} ({time.perf_counter() - started:.0f} s)")
        if not os.path.exists(paths["overviews"]):
            started = time.perf_counter()
            gdal.Translate(paths["overviews"] + ".tmp.tif", paths["plain"],
                           creationOptions=["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=YES",
                                            "NUM_THREADS=ALL_CPUS"])
            _build_overviews(paths["overviews"] + ".tmp.tif")
            os.replace(paths["overviews"] + ".tmp.tif", paths["overviews"])
            log(f"  generated {paths['overviews']} ({time.perf_counter() - started:.0f} s)")
    for cell in (30.0, 5.0):
        paths = dem_paths(cell)
        if not os.path.exists(paths["zstd"]):
            started = time.perf_counter()
            gdal.Translate(paths["zstd"] + ".tmp.tif", paths["plain"], format="COG", creationOptions=ZSTD_COG)
            os.replace(paths["zstd"] + ".tmp.tif", paths["zstd"])
            log(f"  generated {paths['zstd']} ({time.perf_counter() - started:.0f} s)")
    for kind in RELIEF:
        generate_relief(kind, log)
    shade = hillshade_path(5.0)
    if not os.path.exists(shade):
        started = time.perf_counter()
        gdal.DEMProcessing(shade + ".tmp.tif", dem_paths(5.0)["overviews"], "hillshade",
                           creationOptions=["TILED=YES", "COMPRESS=DEFLATE", "NUM_THREADS=ALL_CPUS"])
        dataset = gdal.Open(shade + ".tmp.tif", gdal.GA_Update)
        dataset.BuildOverviews("AVERAGE", [2, 4, 8, 16, 32, 64])
        dataset = None
        os.replace(shade + ".tmp.tif", shade)
        log(f"  generated {shade} ({time.perf_counter() - started:.0f} s)")
    from perspective_relief import culling

    for cell in MAXIMA_CELLS:
        try:  # one there already, of this DEM as it is
            culling.open_maxima(maxima_path(cell), dem_paths(cell)["overviews"], 1)
        except (culling.MaximaError, OSError):
            started = time.perf_counter()
            api.build_maxima(dem_paths(cell)["overviews"], maxima_path(cell))  # in place once complete
            log(f"  generated {maxima_path(cell)} ({time.perf_counter() - started:.0f} s)")


CACHE = {}


def hillshade_path(cell: float) -> str:
    """A hillshade raster of the DEM of `cell` with overviews, as a user gives one (HILLSHADE): gdaldem's
    (Byte, nodata 0 at the edges), tiled and DEFLATE-compressed, with average overviews (gdaladdo -r average)."""
    return dem_paths(cell)["overviews"].replace(".tif", "_hillshade.tif")


def maxima_path(cell: float) -> str:
    """The maxima file (api.build_maxima) of the DEM of `cell` with overviews, which the sweep writes."""
    return dem_paths(cell)["overviews"].replace(".tif", "_maxima.tif")


# The scenes of the maxima rows (render(dem_maxima=)): 35 km, 1200 px, where the near skyline hides
# much (the plateau, and the island's east end looking west) and little (the summit).
HIDDEN_SCENES = (("Omalos 100", OMALOS, 100.0), ("summit 30", SUMMIT, 30.0), ("east end 270", EAST_END, 270.0))
MAXIMA_CELLS = (5.0, 1.9)
HORIZON_OUTPUTS = ("view", "distance", "classes", "horizon", "ground")  # the map outputs rows' outputs


def config(dem: str, observer, azimuth: float, reach: float, read: str = "auto", sampling=None, save: str = "",
           maxima: str = "", hillshade: str = "", outputs=None) -> dict:
    """The render a configuration times (api.render's keywords) and where it saves its images."""
    kwargs = dict(VIEW, dem=dem, observer=list(observer), azimuth=azimuth, max_distance=reach, read=read)
    if outputs:
        kwargs["outputs"] = list(outputs)
    if maxima:
        kwargs["dem_maxima"] = maxima
    if hillshade:
        kwargs["hillshade"] = hillshade
    if sampling:
        kwargs["sampling"] = sampling
    return dict(kwargs=kwargs, save=save)


def measure_group(configs: list, runs: int) -> list:
    """Each configuration in a process of its own, all started together, then `runs` rounds in which
    each renders once, in an order that turns by one each round: the facts of each (cells, levels,
    peak RSS), the medians of its times and its wall per round (`walls`, for ratios round by round)."""
    keys = [json.dumps([c["kwargs"], c["save"], runs]) for c in configs]
    if all(k in CACHE and (not c["save"] or os.path.exists(c["save"])) for k, c in zip(keys, configs)):
        return [CACHE[k] for k in keys]
    plugins = os.path.join(REPO, "build", "qgis-plugins")
    children = []
    for c in configs:
        code = CHILD.format(plugins=plugins, kwargs=json.dumps(c["kwargs"]), save=c["save"])
        children.append(subprocess.Popen(["/usr/bin/python3", "-c", code], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))

    def answer(child):
        line = child.stdout.readline()
        if not line:
            raise RuntimeError(child.stderr.read()[-3000:])
        return line

    for child in children:
        answer(child)  # "ready": loaded and warmed up
    times = [[] for _ in configs]
    for round_ in range(runs):
        for offset in range(len(configs)):
            index = (round_ + offset) % len(configs)
            children[index].stdin.write("run\n")
            children[index].stdin.flush()
            times[index].append(json.loads(answer(children[index])))
    out = []
    for index, child in enumerate(children):
        child.stdin.write("end\n")
        child.stdin.flush()
        facts = json.loads(answer(child))
        child.wait()
        if times[index]:
            facts.update({key: statistics.median(t[key] for t in times[index]) for key in ("wall", "read", "core")})
        facts["walls"] = [t["wall"] for t in times[index]]
        out.append(facts)
        CACHE[keys[index]] = facts
    with open(os.path.join(OUT, "cache.json"), "w", encoding="utf-8") as handle:
        json.dump(CACHE, handle)
    return out


def slope(xs, ys) -> float:
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    mx, my = statistics.mean(lx), statistics.mean(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)


class _Images:
    def __init__(self, path):
        import numpy as np

        data = np.load(path)
        self.view, self.classes, self.distance, self.skyline = (data[k] for k in ("view", "classes", "distance",
                                                                                     "skyline"))

        class Camera:
            image_height = data["view"].shape[0]

        self.camera = Camera()


def markdown(headers, rows) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="timed rounds after the warm-up (default 5)")
    parser.add_argument("--generate-only", action="store_true")
    parser.add_argument("--no-reference", action="store_true", help="skip the exhaustive references (slow)")
    parser.add_argument("--reuse", action="store_true", help="reuse the measurements of the last run (cache.json)")
    args = parser.parse_args(argv)
    from bench import metrics

    started = time.perf_counter()
    print("fine-DEM sweep: generating the DEMs (once) into", FOLDER)
    generate()
    if args.generate_only:
        return 0
    os.makedirs(OUT, exist_ok=True)
    if args.reuse and os.path.exists(os.path.join(OUT, "cache.json")):
        with open(os.path.join(OUT, "cache.json"), encoding="utf-8") as handle:
            CACHE.update(json.load(handle))
    rows = []

    def group(entries):
        """Measure `entries` (label, cell, kind, observer, azimuth, reach, read, lod_pixels) together, as rows."""
        configs = []
        for label, cell, kind, observer, azimuth, reach, read, lod_pixels in entries:
            file_kind = "overviews" if kind in ("maxima", "hillshade", "horizon") else kind
            dem = (dem_paths(cell)[file_kind] if cell != 30.0 or kind in ("plain", "zstd")
                   else dem_paths(cell)["plain"])
            sooner = "" if lod_pixels == 1.0 else f"_lod{lod_pixels:g}"
            save = (os.path.join(OUT, f"images_{label.replace(' ', '_')}_{cell:g}_{kind}_{read}_{reach:.0f}{sooner}.npz")
                    if reach == 35000.0 else "")
            configs.append(config(dem, observer, azimuth, reach, read=read, save=save,
                                  sampling=None if lod_pixels == 1.0 else {"lod_pixels": lod_pixels},
                                  maxima=maxima_path(cell) if kind == "maxima" else "",
                                  hillshade=hillshade_path(cell) if kind == "hillshade" else "",
                                  outputs=HORIZON_OUTPUTS if kind == "horizon" else None))
        for entry, c, facts in zip(entries, configs, measure_group(configs, args.runs)):
            label, cell, kind, observer, azimuth, reach, read, lod_pixels = entry
            row = dict(scene=label, cell=cell, dem=kind, read_mode=read, reach=reach, lod_pixels=lod_pixels,
                       images=c["save"], **facts)
            rows.append(row)
            print(f"  {label:8s} {cell:5g} m {kind:9s} read={read:5s} lod_pixels={lod_pixels:g} {reach / 1000:4.0f} km: "
                  f"wall {facts['wall']:.3f} s (read {facts['read']:.3f}, core {facts['core']:.3f}), "
                  f"{facts['cells'] / 1e6:.2f} M cells, RSS {facts['rss_mb']:.0f} MB", flush=True)

    # The target scene: 35 km, 1200 px, per DEM; the full-resolution window too, for the cost it replaces;
    # and coarser levels sooner: the cost in error of reading level k where its cell spans lod_pixels pixels.
    summit = []
    for cell in CELLS:
        for kind in (("plain",) if cell == 30.0 else ("overviews", "plain")):
            summit.append(("summit", cell, kind, SUMMIT, 30.0, 35000.0, "auto", 1.0))
        if cell in (30.0, 5.0):
            summit.append(("summit", cell, "zstd", SUMMIT, 30.0, 35000.0, "auto", 1.0))
        if cell in (10.0, 5.0):
            summit.append(("summit", cell, "plain", SUMMIT, 30.0, 35000.0, "wedge", 1.0))
        if cell == 5.0:
            summit.append(("summit", cell, "hillshade", SUMMIT, 30.0, 35000.0, "auto", 1.0))
    for cell in (10.0, 5.0):
        for lod_pixels in SOONER:
            summit.append(("summit", cell, "overviews", SUMMIT, 30.0, 35000.0, "auto", lod_pixels))
    for kind in RELIEF:  # the same, on the 5 m DEM with microrelief
        for lod_pixels in (1.0,) + SOONER:
            summit.append(("summit", 5.0, kind, SUMMIT, 30.0, 35000.0, "auto", lod_pixels))
    group(summit)
    # Reach: 5 to 50 km along the island, on the 30 m and the finest DEM with overviews.
    group([("west", cell, "overviews" if cell != 30.0 else "plain", EAST_END, 270.0, reach, "auto", 1.0)
           for cell in (30.0, 1.9) for reach in REACHES])

    # The far terrain the near skyline hides left unread (DEM maxima), against the same DEM read whole, a
    # group a scene.
    for label, observer, azimuth in HIDDEN_SCENES:
        group([(label, 30.0, "plain", observer, azimuth, 35000.0, "auto", 1.0)] +
              [(label, cell, kind, observer, azimuth, 35000.0, "auto", 1.0)
               for cell in MAXIMA_CELLS for kind in ("overviews", "maxima")])

    # OUTPUT_HORIZON and OUTPUT_GROUND from the levels the view reads, against one full-resolution window.
    group([("map outputs", cell, "horizon", SUMMIT, 30.0, 35000.0, read, 1.0)
           for cell in (5.0, 1.9) for read in ("auto", "wedge")])

    # Errors against the exhaustive full-resolution reference (no levels, no shortcuts).
    errors, point_errors = [], []
    if not args.no_reference:
        for cell, surface in ((10.0, ""), (5.0, "")) + tuple((5.0, kind) for kind in RELIEF):
            reference_path = os.path.join(OUT, f"reference_{cell:g}{'_' + surface if surface else ''}.npz")
            if not os.path.exists(reference_path):
                print(f"  reference at {cell:g} m {surface} (exhaustive) ...", flush=True)
                measure_group([config(dem_paths(cell)[surface or "plain"], SUMMIT, 30.0, 35000.0, read="wedge",
                                      sampling=api.REFERENCE_SAMPLING, save=reference_path)], 0)
            reference = _Images(reference_path)
            # The same view 4 times as wide (and high), exhaustive too: each 4 x 4 block's mean shade stands
            # for what a camera's pixel takes in, its whole footprint.
            means_path = reference_path.replace(".npz", f"_x{SUPERSAMPLE}.npz")
            if not os.path.exists(means_path):
                print(f"  reference at {cell:g} m {surface}, {SUPERSAMPLE} times as wide (exhaustive) ...", flush=True)
                means = config(dem_paths(cell)[surface or "plain"], SUMMIT, 30.0, 35000.0, read="wedge",
                               sampling=api.REFERENCE_SAMPLING, save=means_path)
                means["kwargs"]["image_width"] = SUPERSAMPLE * VIEW["image_width"]
                measure_group([means], 0)
            supersampled = _Images(means_path)
            point_errors.append(dict(cell=cell, dem=surface or "plain", shade_means=metrics.shade_change_against_pixel_means(
                reference, supersampled, SUPERSAMPLE)))
            for row in rows:
                if (row["scene"] == "summit" and row["cell"] == cell and row["images"] and row["dem"] != "hillshade" and
                        (row["dem"] in RELIEF) == bool(surface) and (not surface or row["dem"] == surface)):
                    images = _Images(row["images"])
                    found = metrics.all_metrics(images, reference)
                    found["shade_means"] = metrics.shade_change_against_pixel_means(images, supersampled, SUPERSAMPLE)
                    errors.append(dict(cell=cell, dem=row["dem"], read_mode=row["read_mode"],
                                       lod_pixels=row["lod_pixels"], wall=row["wall"], cells=row["cells"],
                                       row=row, **found))

    base = next(r for r in rows if r["scene"] == "summit" and r["cell"] == 30.0 and r["dem"] == "plain")
    for row in rows:  # the wall against the 30 m DEM's, round by round (the same group's rounds)
        if row["scene"] == "summit":
            row["wall_ratio"] = statistics.median(w / b for w, b in zip(row["walls"], base["walls"]))

    def own_memory(row) -> str:
        """What the renders add to the process at their peak, against the cells read (float32) and the outputs;
        with a HILLSHADE given, its cells too, as many as the DEM's (its grids float32 as the heights)."""
        cells = row["cells"] * (2 if row["dem"] == "hillshade" else 1)
        return f"{(row['rss_mb'] - row['base_mb']) / (cells * 4 / 2 ** 20 + row['outputs_mb']):.2f}"

    zstd = {r["cell"]: r for r in rows if r["scene"] == "summit" and r["dem"] == "zstd"}
    zstd_ratio = statistics.median(w / b for w, b in zip(zstd[5.0]["walls"], zstd[30.0]["walls"]))
    target_rows = []
    for row in rows:
        if row["scene"] != "summit" or row["lod_pixels"] != 1.0:
            continue
        wall_ratio = row["wall_ratio"]
        rss_ratio = row["rss_mb"] / base["rss_mb"]
        target_rows.append([f"{row['cell']:g} m", file_label(row["dem"]), row["read_mode"], f"{row['wall']:.3f}",
                            f"{row['read']:.3f}", f"{row['core']:.3f}", f"{row['cells'] / 1e6:.2f}",
                            f"{row['rss_mb']:.0f}", f"{wall_ratio:.2f}", f"{rss_ratio:.2f}", own_memory(row)])
    by_cell = [r for r in rows if r["scene"] == "summit" and r["read_mode"] == "auto" and r["lod_pixels"] == 1.0 and
               (r["dem"] == "overviews" or (r["cell"] == 30.0 and r["dem"] == "plain"))]
    cell_slope = slope([r["cell"] for r in by_cell], [r["read"] + r["core"] for r in by_cell])
    reach_slopes = {}
    for cell in (30.0, 1.9):
        line = [r for r in rows if r["scene"] == "west" and r["cell"] == cell]
        reach_slopes[cell] = slope([r["reach"] for r in line], [r["read"] + r["core"] for r in line])

    text = ["# Fine-DEM sweep", "",
            f"Lefka Ori resampled cubic from SRTM1, UTM 35N, tiled DEFLATE GeoTIFFs in {FOLDER}; observer on the "
            "2211 m summit looking 30 deg, 1200 px, 35 km; median of "
            f"{args.runs} rounds after a warm-up, each configuration in a process of its own (peak RSS its own), "
            "the configurations of a table rendering in turn each round; wall / 30 m is the median of the "
            "rounds' ratios. "
            "read includes the hillshade of the levels. memory / (cells + outputs): what the renders add to the "
            "process at their peak (VmHWM less the RSS after a 1 km render of the same view, which loads the "
            "libraries), against the cells read as float32 plus the outputs (with a HILLSHADE given, the "
            "hillshade's cells too: as many as the DEM's, read in pieces that hold the same bands).", "",
            markdown(["DEM", "file", "read", "wall s", "read s", "core s", "M cells", "peak RSS MB",
                      "wall / 30 m", "RSS / 30 m", "memory / (cells + outputs)"], target_rows), "",
            "Targets: with overviews, the 5 m DEM's wall at most 2x the 30 m DEM's, peak RSS at most 1.5x; "
            "memory at most 1.5 times the cells read plus the outputs. The COG rows hold the same DEMs as "
            "cloud-optimised GeoTIFFs compressed with ZSTD and the horizontal predictor (average overviews; "
            "the others DEFLATE with the floating-point predictor); wall / 30 m is against the DEFLATE 30 m "
            f"DEM's, and the 5 m COG's wall is {zstd_ratio:.2f} times the 30 m COG's.", "",
            f"Slope of render time (read + core) against cell size, 30 m to 1.9 m with overviews: "
            f"{cell_slope:.2f} (target |slope| <= 0.15).", "",
            "Slope of render time against reach, 5 to 50 km looking west along the island: " +
            ", ".join(f"{cell:g} m: {value:.2f}" for cell, value in reach_slopes.items()) + " (target <= 0.5).", "",
            markdown(["DEM", "reach km", "wall s", "read s", "core s", "M cells", "peak RSS MB",
                      "memory / (cells + outputs)"],
                     [[f"{r['cell']:g} m {r['dem']}", f"{r['reach'] / 1000:g}", f"{r['wall']:.3f}", f"{r['read']:.3f}",
                       f"{r['core']:.3f}", f"{r['cells'] / 1e6:.2f}", f"{r['rss_mb']:.0f}", own_memory(r)]
                      for r in rows if r["scene"] == "west"])]
    if errors:
        text += ["", "Error against the exhaustive full-resolution reference (targets: skyline RMS <= 0.25 px, "
                 "max <= 1 px, class change <= 0.5 %):", "",
                 markdown(["DEM", "file", "read", "lod_pixels", "wall s", "wall / 30 m", "M cells", "skyline RMS px",
                           "skyline max px", "class change %", "shade change %", "shade vs pixel means %"],
                          [[f"{e['cell']:g} m", file_label(e["dem"]), e["read_mode"], f"{e['lod_pixels']:g}", f"{e['wall']:.3f}",
                            f"{e['row']['wall_ratio']:.2f}", f"{e['cells'] / 1e6:.2f}", f"{e['skyline_rms_px']:.3f}",
                            f"{e['skyline_max_px']:.3f}", f"{100 * e['class_change']:.3f}",
                            f"{100 * e['shade_change']:.2f}", f"{100 * e['shade_means']:.2f}"] for e in errors]), "",
                 f"shade vs pixel means: the share of ground pixels whose shade class lies more than half a class "
                 f"from the mean shade of their {SUPERSAMPLE} x {SUPERSAMPLE} pixels in the same exhaustive render {SUPERSAMPLE} "
                 "times as wide, which stands for what a camera's pixel takes in, the light of its whole footprint "
                 "(shade change compares with the exhaustive render's one point of terrain a pixel). The exhaustive "
                 "render itself differs from the pixel means in " +
                 ", ".join(f"{100 * p['shade_means']:.2f} % ({p['cell']:g} m {file_label(p['dem'])})"
                           for p in point_errors) + ".", "",
                 "lod_pixels is the sampling option that reads level k from where its cell spans that many "
                 "pixels (1, the default: one); larger values read coarser levels sooner, trading error for "
                 "cells read. The DEMs resampled from 30 m hold no detail finer than 30 m; the microrelief ones "
                 "add it (value noise of 10 to 40 m wavelength, 2 or 6 m RMS, clear of the observer's first "
                 "200 to 600 m), as a LiDAR terrain model holds rocks, banks and gullies."]
    text += ["", *_hidden_table(rows), "", *_map_outputs_table(rows)]
    with open(os.path.join(OUT, "fine.md"), "w", encoding="utf-8") as handle:
        handle.write("\n".join(text) + "\n")
    with open(os.path.join(OUT, "fine.csv"), "w", encoding="utf-8") as handle:
        keys = list(dict.fromkeys(k for row in rows for k in row if k not in ("images", "walls")))
        handle.write(",".join(keys) + "\n")
        for row in rows:
            handle.write(",".join(str(row.get(k, "")) for k in keys) + "\n")
    _plot(rows, errors, os.path.join(OUT, "fine.png"))
    print("\n".join(text))
    print(f"\nresults in {os.path.relpath(OUT, REPO)}/ ({time.perf_counter() - started:.0f} s)")
    return 0


def _map_outputs_table(rows) -> list:
    """The rows of a render with the horizon and the ground (HORIZON_OUTPUTS): by levels, and in one
    full-resolution window (read='wedge')."""
    out = [[f"{r['cell']:g} m", "by levels" if r["read_mode"] == "auto" else "one full-resolution window",
            f"{r['wall']:.3f}", f"{r['cells'] / 1e6:.2f}", f"{r['rss_mb']:.0f}"]
           for r in rows if r["scene"] == "map outputs"]
    return ["A render with OUTPUT_HORIZON and OUTPUT_GROUND too (the summit view, 35 km, 1200 px, DEMs with "
            "overviews): the horizon's and the ground's heights from the levels the view reads, against one "
            "full-resolution window:", "",
            markdown(["DEM", "read", "wall s", "M cells", "peak RSS MB"], out)]


def _hidden_table(rows) -> list:
    """The maxima rows: per scene, the 30 m DEM and the fine DEMs read whole and with their maxima, the
    wall against the 30 m's round by round, and whether the view is the full read's bit for bit."""
    import numpy as np

    out = []
    for label, _, _ in HIDDEN_SCENES:
        scene = [r for r in rows if r["scene"] == label]
        base = next(r for r in scene if r["cell"] == 30.0)
        for row in scene:
            row["wall_ratio"] = statistics.median(w / b for w, b in zip(row["walls"], base["walls"]))
            same = ""
            if row["dem"] == "maxima":
                full = next(r for r in scene if r["cell"] == row["cell"] and r["dem"] == "overviews")
                a, b = np.load(row["images"]), np.load(full["images"])
                same = "yes" if all(np.array_equal(a[k], b[k], equal_nan=True) for k in a.files) else "NO"
            out.append([label, f"{row['cell']:g} m", "overviews + maxima" if row["dem"] == "maxima" else row["dem"],
                        f"{row['wall']:.3f}", f"{row['read']:.3f}", f"{row['core']:.3f}", f"{row['cells'] / 1e6:.2f}",
                        f"{row['rss_mb']:.0f}", f"{row['wall_ratio']:.2f}", same])
    return ["Far terrain hidden behind the near skyline left unread: each fine DEM with overviews, read by levels "
            "(overviews) and given its maxima (render(dem_maxima=), 'Build DEM maxima'), 35 km, 1200 px; M cells "
            "are the cells read; same: the view, distance, classes and skyline equal the full read's bit for bit.",
            "", markdown(["scene", "DEM", "file", "wall s", "read s", "core s", "M cells", "peak RSS MB",
                          "wall / 30 m", "same"], out)]


def _plot(rows, errors, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (left, right, pareto) = plt.subplots(1, 3, figsize=(16, 4.2))
    for kind, marker in (("overviews", "o"), ("plain", "s")):
        line = sorted((r for r in rows if r["scene"] == "summit" and r["read_mode"] == "auto" and
                       r["lod_pixels"] == 1.0 and (r["dem"] == kind or (r["cell"] == 30.0 and r["dem"] == "plain"))),
                      key=lambda r: r["cell"])
        left.plot([r["cell"] for r in line], [r["read"] + r["core"] for r in line], marker=marker,
                  label=f"by levels, {'with' if kind == 'overviews' else 'without'} overviews")
    full = sorted((r for r in rows if r["read_mode"] == "wedge"), key=lambda r: r["cell"])
    if full:
        left.plot([r["cell"] for r in full], [r["read"] + r["core"] for r in full], marker="x", linestyle="none",
                  color="k", label="one full-resolution window")
    left.set(xscale="log", yscale="log", xlabel="DEM cell (m)", ylabel="read + core (s)",
             title="35 km, 1200 px, by cell size")
    left.legend(fontsize=8)
    for cell in (30.0, 1.9):
        line = sorted((r for r in rows if r["scene"] == "west" and r["cell"] == cell), key=lambda r: r["reach"])
        right.plot([r["reach"] / 1000 for r in line], [r["read"] + r["core"] for r in line], marker="o",
                   label=f"{cell:g} m")
    right.set(xscale="log", yscale="log", xlabel="reach (km)", ylabel="read + core (s)", title="by reach")
    right.legend(fontsize=8)
    for cell, kind in ((10.0, "overviews"), (5.0, "overviews")) + tuple((5.0, kind) for kind in RELIEF):
        line = sorted((e for e in errors if e["cell"] == cell and e["dem"] == kind and e["read_mode"] == "auto"),
                      key=lambda e: e["lod_pixels"])
        if line:
            label = f"{cell:g} m" + (f" + {RELIEF[kind]:g} m microrelief" if kind in RELIEF else "")
            pareto.plot([e["wall"] for e in line], [e["skyline_rms_px"] for e in line], marker="o", label=label)
            for e in line:
                pareto.annotate(f"{e['lod_pixels']:g}", (e["wall"], e["skyline_rms_px"]), fontsize=7,
                                textcoords="offset points", xytext=(4, 4))
    pareto.axhline(0.25, color="grey", linestyle="--", linewidth=0.8)
    pareto.set(xlabel="wall (s)", ylabel="skyline RMS against the reference (px)",
               title="coarser levels sooner (labels: lod_pixels); dashed: target")
    if errors:
        pareto.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)


if __name__ == "__main__":
    sys.exit(main())
