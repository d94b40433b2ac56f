"""The map outputs against peers and against the plain render.

- Cost: the core time with the ground raster, the footprint or the horizon asked for,
  against the default render, at 4000 x 2667 on the Lefka Ori scenes (median of 15
  alternated rounds), and the time of the mapping step itself.
- Footprint: agreement and Jaccard index of the visible sets against gdal_viewshed and
  GRASS r.viewshed (when installed), inside our field of view, on Lefka Ori warped to UTM
  34N at 30 m, from the Omalos plateau and from the 2211 m summit over 15 km, the observer
  at its cell's centre for all three, eye 1.5 m, k = 1/7 on every side, and each visible
  set's speckle (hidden cells whose 8 neighbours are seen).
- Horizon: our OUTPUT_HORIZON elevations against r.horizon (when GRASS is installed), in degrees.

Run: ``/usr/bin/python3 bench/view_map.py [--quick]`` (``make bench`` runs it); writes
``bench/results/view_map.md`` (``bench/results/quick/`` with --quick).
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from osgeo import gdal

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "build" / "qgis-plugins"))

import perspective_relief as pr  # noqa: E402
from bench.peers import visible_on_window  # noqa: E402
from perspective_relief import view_map  # noqa: E402

gdal.UseExceptions()
LEFKA = REPO.parent / "shared" / "data" / "dem" / "crete_lefka_ori_srtm1" / "lefka_ori_srtm1_35.15-35.50N_23.75-24.30E.tif"
SCENES = {
    "valley": dict(observer=(24.2095, 35.4045), target=(24.0869, 35.2977)),
    "summit": dict(observer=(24.1161, 35.2981), azimuth=270.0),
}
OMALOS = (23.90, 35.33)
OMALOS_TARGET = (24.08, 35.29)
SUMMIT, SUMMIT_AZIMUTH = (24.1161, 35.2981), 270.0  # the 2211 m top, looking west
K = 1.0 / 7.0


def scene_kwargs(name):
    s = SCENES[name]
    kwargs = dict(dem=str(LEFKA), observer=s["observer"], observer_crs="EPSG:4326")
    if "target" in s:
        kwargs.update(target=s["target"], target_crs="EPSG:4326")
    else:
        kwargs.update(azimuth=s["azimuth"])
    return kwargs


def cost(width: int, rounds: int) -> list[dict]:
    rows = []
    for name in SCENES:
        kwargs = scene_kwargs(name)
        variants = {"default": ("view", "distance", "classes")}
        for extra in ("ground", "footprint", "horizon"):
            variants[extra] = ("view", "distance", "classes", extra)
        core = {key: [] for key in variants}
        mapped = {key: [] for key in variants}
        pr.render(image_width=width, **kwargs)  # warm-up
        for _ in range(rounds):
            for key, outputs in variants.items():  # alternated, as the machine's speed drifts
                result = pr.render(image_width=width, outputs=outputs, **kwargs)
                core[key].append(result.timings["core"])
                mapped[key].append(result.timings.get("map", 0.0))
        base = statistics.median(core["default"])
        for key in variants:
            # Per round, against that round's default: the machine's drift between rounds cancels.
            paired = [c / d for c, d in zip(core[key], core["default"])]
            total = [(c + m) / d for c, m, d in zip(core[key], mapped[key], core["default"])]
            rows.append(dict(scene=name, width=width, output=key, core=statistics.median(core[key]),
                             core_ratio=statistics.median(core[key]) / base, paired=statistics.median(paired),
                             map=statistics.median(mapped[key]), total_ratio=statistics.median(total)))
    return rows


def utm_dem(folder: str) -> str:
    path = os.path.join(folder, "lefka_utm34.tif")
    gdal.Warp(path, str(LEFKA), dstSRS="EPSG:32634", xRes=30, yRes=30, resampleAlg="bilinear")
    return path


def grass(folder: str, dem: str, lines: list[str]) -> None:
    script = os.path.join(folder, "grass.sh")
    Path(script).write_text("#!/bin/sh\nset -e\n" + "\n".join([f"r.in.gdal -o input={dem} output=dem --quiet --overwrite",
                                                               "g.region raster=dem"] + lines) + "\n")
    os.chmod(script, 0o755)
    subprocess.run(["grass", "--tmp-location", "EPSG:32634", "--exec", script], check=True, capture_output=True,
                   text=True, timeout=900)


# The footprint's viewpoints: (name, observer lon/lat, target lon/lat or None, azimuth or None).
FOOTPRINT_VIEWS = (("Omalos", OMALOS, OMALOS_TARGET, None), ("summit", SUMMIT, None, SUMMIT_AZIMUTH))


def isolated_hidden(seen: np.ndarray, inside: np.ndarray) -> int:
    """Cells inside the field of view called hidden whose 8 neighbours are all seen: a visible set's
    speckle (a cell hidden by terrain just in front of it may be, but rarely with every neighbour seen)."""
    pad = np.pad(seen, 1)
    rows, cols = seen.shape
    neighbours = [pad[1 + i:1 + i + rows, 1 + j:1 + j + cols] for i in (-1, 0, 1) for j in (-1, 0, 1) if i or j]
    return int((inside & ~seen & np.logical_and.reduce(neighbours)).sum())


def cell_centre(dem: str, x: float, y: float) -> tuple[float, float]:
    """The centre of the DEM cell holding (x, y) (a north-up grid)."""
    g = gdal.Open(dem).GetGeoTransform()
    return g[0] + (math.floor((x - g[0]) / g[1]) + 0.5) * g[1], g[3] + (math.floor((y - g[3]) / g[5]) + 0.5) * g[5]


def footprint_and_horizon(folder: str, widths) -> tuple[list[dict], list[dict]]:
    import pyproj

    dem = utm_dem(folder)
    to_utm = pyproj.Transformer.from_crs(4326, 32634, always_xy=True)
    have_grass = shutil.which("grass") is not None
    rows = []
    for view, lonlat, target_lonlat, azimuth in FOOTPRINT_VIEWS:
        # At a cell centre, where the peers put the observer: there our bilinear ground is the cell's
        # value, so the eye is the same for all (off it, 1.9 m lower on the summit). From the summit
        # toward azimuth 30, 9 m off the centre our eye sees under half the cells (8 300 against 17 845).
        observer = cell_centre(dem, *to_utm.transform(*lonlat))
        aim = dict(target=to_utm.transform(*target_lonlat)) if target_lonlat else dict(azimuth=azimuth)
        results = {width: pr.render(dem, observer, image_width=width, refraction=K, outputs=("footprint",), **aim)
                   for width in widths}
        peers = {}
        out = os.path.join(folder, f"gdal_viewshed_{view}.tif")
        subprocess.run(["gdal_viewshed", "-q", "-ox", str(observer[0]), "-oy", str(observer[1]), "-oz", "1.5",
                        "-tz", "0", "-md", "15000", "-cc", str(1 - K), dem, out], check=True)
        peers["gdal_viewshed"] = out
        if have_grass:
            vs = os.path.join(folder, f"r_viewshed_{view}.tif")
            grass(folder, dem, [f"r.viewshed -c -r -b input=dem output=vs coordinates={observer[0]:.3f},"
                                f"{observer[1]:.3f} observer_elevation=1.5 target_elevation=0 "
                                f"max_distance=15000 refraction_coeff={K:.6f} --quiet --overwrite",
                                f"r.out.gdal -c input=vs output={vs} format=GTiff type=Byte --quiet --overwrite"])
            peers["r.viewshed"] = vs
        for width, result in results.items():
            inside = result.footprint != view_map.FOOTPRINT_NODATA
            masks = {name: visible_on_window(dem, path, result.window) & inside for name, path in peers.items()}
            masks["ours"] = (result.footprint >= 1) & inside
            names = list(masks)
            for i, a in enumerate(names):
                for b in names[i + 1:]:
                    ma, mb = masks[a], masks[b]
                    rows.append(dict(view=view, width=width, a=a, b=b, cells=int(inside.sum()), seen_a=int(ma.sum()),
                                     seen_b=int(mb.sum()), agreement=float(np.mean(ma[inside] == mb[inside])),
                                     jaccard=float((ma & mb).sum() / max(1, (ma | mb).sum())),
                                     isolated_a=isolated_hidden(ma, inside), isolated_b=isolated_hidden(mb, inside)))
    horizon_rows = []
    if have_grass:
        observer = to_utm.transform(*OMALOS)
        raised = os.path.join(folder, "raised.tif")
        gdal.Translate(raised, dem)
        dataset = gdal.Open(raised, gdal.GA_Update)
        g = dataset.GetGeoTransform()
        c, r = int((observer[0] - g[0]) / g[1]), int((observer[1] - g[3]) / g[5])
        band = dataset.GetRasterBand(1)
        band.WriteArray(band.ReadAsArray(c, r, 1, 1) + 1.5, c, r)
        dataset = band = None
        csv = os.path.join(folder, "horizon.csv")
        grass(folder, raised, [f"r.horizon -d -c elevation=dem coordinates={observer[0]:.3f},{observer[1]:.3f} "
                               f"step=0.05 maxdistance=15000 file={csv} --quiet"])
        table = np.loadtxt(csv, delimiter=",", skiprows=1, ndmin=2)
        order = np.argsort(table[:, 0])
        for width in widths:
            result = pr.render(dem, observer, target=to_utm.transform(*OMALOS_TARGET), image_width=width,
                               refraction=K, curvature=True,
                               outputs=("horizon",))
            h = result.horizon
            peer = np.interp(h["azimuth_deg"], table[order, 0], table[order, 1], period=360.0)
            diff = h["elevation_deg"] - peer
            diff = diff[np.isfinite(diff)]
            horizon_rows.append(dict(width=width, columns=int(diff.size), rms=float(np.sqrt(np.mean(diff ** 2))),
                                     max=float(np.max(np.abs(diff))), mean=float(np.mean(diff))))
    return rows, horizon_rows


def report(cost_rows, agreement_rows, horizon_rows, notes) -> str:
    lines = ["# Map outputs: cost and agreement with peers", ""]
    lines += ["## Cost at the core (median of alternated runs)", "",
              "core / default: the ratio of the medians; paired: the median of each round's ratio to that "
              "round's default; with mapping: (core + mapping step) / default, paired likewise.", "",
              "| scene | width | output asked | core s | core / default | paired | mapping step s | with mapping |",
              "|---|---|---|---|---|---|---|---|"]
    for r in cost_rows:
        lines.append(f"| {r['scene']} | {r['width']} | {r['output']} | {r['core']:.3f} | {r['core_ratio']:.2f} | "
                     f"{r['paired']:.2f} | {r['map']:.3f} | {r['total_ratio']:.2f} |")
    lines += ["", "## Footprint: visible sets inside our field of view (Lefka Ori, UTM 34N 30 m, 15 km, the observer at "
              "its cell's centre, eye 1.5 m, k = 1/7)", "",
              "isolated a, b: cells inside called hidden whose 8 neighbours are all seen.", "",
              "| view | width | a | b | cells | seen a | seen b | agreement | Jaccard | isolated a | isolated b |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in agreement_rows:
        lines.append(f"| {r['view']} | {r['width']} | {r['a']} | {r['b']} | {r['cells']} | {r['seen_a']} | "
                     f"{r['seen_b']} | {100 * r['agreement']:.2f} % | {r['jaccard']:.3f} | {r['isolated_a']} | "
                     f"{r['isolated_b']} |")
    if horizon_rows:
        lines += ["", "## Horizon elevation against r.horizon -d -c (step 0.05, 15 km, eye 1.5 m in the "
                  "observer's cell; interpolated to our columns)", "", "| width | columns | RMS deg | max deg | mean deg |",
                  "|---|---|---|---|---|"]
        for r in horizon_rows:
            lines.append(f"| {r['width']} | {r['columns']} | {r['rms']:.3f} | {r['max']:.3f} | {r['mean']:+.3f} |")
    lines += ["", *notes, ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="1200 px, 3 rounds")
    args = parser.parse_args(argv)
    out_dir = REPO / "bench" / "results" / ("quick" if args.quick else "")
    out_dir.mkdir(parents=True, exist_ok=True)
    notes = []
    if not LEFKA.exists():
        (out_dir / "view_map.md").write_text(f"# Map outputs\n\nSkipped: {LEFKA} is not there.\n")
        return 0
    width, rounds = (1200, 3) if args.quick else (4000, 15)
    started = time.perf_counter()
    cost_rows = cost(width, rounds)
    with tempfile.TemporaryDirectory() as folder:
        agreement_rows, horizon_rows = footprint_and_horizon(folder, (1200,) if args.quick else (1200, 4000))
    if shutil.which("grass") is None:
        notes.append("GRASS is not installed: r.viewshed and r.horizon were skipped.")
    notes.append(f"Ran in {time.perf_counter() - started:.0f} s.")
    text = report(cost_rows, agreement_rows, horizon_rows, notes)
    (out_dir / "view_map.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
