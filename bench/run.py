"""Benchmark run time against error (issue 3).

For every scene and image width: a reference render (``api.REFERENCE_SAMPLING``),
then sampling strategies swept over their parameter, each compared with the
reference by ``bench.metrics``:

- ``paper``: the method paper's plain exponential schedule, step = growth_pixels
  x pixel angle x distance, with no cap, no level of detail, no early exit and no
  crest refinement;
- ``uniform``: plain constant steps of max_step_cells DEM cells, same switches off;
- ``default``: the engine's defaults (``sampling=None``);
- ``ablation``: the defaults with one skipping feature turned off at a time, and
  with one thread instead of all.

Then the cost growth (log-log slopes of core time against image width, reach and
DEM cell size), the touch-once floor of a 4000 x 2667 Lefka Ori view, and (in the
full mode, or with ``--peers``) the peers of ``bench.peers``.

Usage::

    /usr/bin/python3 bench/run.py            # full: several scenes, widths 360/1200/4000, 5 runs each
    /usr/bin/python3 bench/run.py --quick    # under a minute: two scenes, 360/1200, 1 timed run each
    /usr/bin/python3 bench/run.py --replot   # redraw the PNGs from an existing bench.csv
    /usr/bin/python3 bench/run.py --many     # only the batch of many viewpoints (bench/many.py)

Writes under ``bench/results/`` (``bench/results/quick/`` for --quick): bench.csv,
cost.csv, pareto.png, pareto_all.png, peers.json and summary.md.
"""
from __future__ import annotations

import argparse
import csv
import datetime
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLUGIN_ROOT = os.path.join(REPO, "build", "qgis-plugins")
if not os.path.isdir(os.path.join(PLUGIN_ROOT, "perspective_relief")):
    sys.exit(f"{PLUGIN_ROOT}/perspective_relief is missing: run `make plugin` first")
sys.path[:0] = [REPO, PLUGIN_ROOT]

import numpy as np  # noqa: E402
from osgeo import gdal  # noqa: E402

import perspective_relief as pr  # noqa: E402
from perspective_relief import api  # noqa: E402

from bench import metrics, scenes  # noqa: E402
from bench.timing import timed_pair, timed_render  # noqa: E402

gdal.UseExceptions()

# The plain schedules of the comparison: every engine shortcut off (the growth floor too, where the
# engine has one), steps uncapped for the paper's.
NO_FLOOR = {"min_growth": 0.0} if "min_growth" in api.SAMPLING_KEYS else {}
PAPER = {"schedule": "exponential", "refine_peaks": False, "lod": False, "early_exit": False,
         "max_step_cells": 1e6, **NO_FLOOR}
UNIFORM = {"schedule": "uniform", "refine_peaks": False, "lod": False, "early_exit": False, **NO_FLOOR}
GROWTHS = (0.5, 1.0, 2.0, 4.0, 8.0)
UNIFORM_STEPS = (0.5, 1.0, 2.0)
ABLATIONS = (("lod=False", {"lod": False}), ("early_exit=False", {"early_exit": False}),
             ("refine_peaks=False", {"refine_peaks": False}),
             ("column_order=interleaved", {"column_order": "interleaved"}))
ABLATIONS += (("min_growth=0", NO_FLOOR),) if NO_FLOOR else ()
# Up to this width the reference is timed like the rest (a warm-up, then the median of the runs), in
# alternation with the default; wider, its one run (15 to 20 s at 4000 px) is timed.
PAIRED_REFERENCE_WIDTH = 1200

# A check that the reference has converged: half its steps again.
FINER_REFERENCE = dict(api.REFERENCE_SAMPLING, growth_pixels=0.025, max_step_cells=0.025, min_step=0.005)

TARGETS = {"skyline_rms_px": 0.25, "skyline_max_px": 1.0, "class_change": 0.005, "reference_slowdown": 20.0,
           "floor_ratio": 3.0}
METRIC_KEYS = ("skyline_rms_px", "skyline_max_px", "class_change", "distance_rel_median", "distance_rel_p95",
               "shade_change")
NOT_OFFERED = []


@dataclass(frozen=True)
class Strategy:
    """One sampling configuration: its family (a Pareto line), label, swept value, sampling dict and threads."""

    family: str
    label: str
    parameter: float | None
    sampling: dict | None
    threads: int = 0
    read: str = "wedge"


def strategies() -> list:
    """Every strategy of the sweep, the default first (its first run warms the scene up)."""
    out = [Strategy("default", "engine defaults", None, None)]
    out += [Strategy("paper", f"growth_pixels={g:g}", g, dict(PAPER, growth_pixels=g)) for g in GROWTHS]
    out += [Strategy("uniform", f"max_step_cells={c:g}", c, dict(UNIFORM, max_step_cells=c)) for c in UNIFORM_STEPS]
    out += [Strategy("ablation", label, None, sampling) for label, sampling in ABLATIONS]
    out.append(Strategy("ablation", "threads=1", None, None, threads=1))
    out.append(Strategy("ablation", "read=whole DEM", None, None, read="whole"))
    return out


@dataclass(frozen=True)
class Mode:
    """How much to run."""

    name: str
    scene_names: tuple | None
    widths: tuple
    repeats: int
    width_sweep: tuple
    distance_sweep_km: tuple
    fractal_km: float
    sweep_paper: bool
    cell_sweep_m: tuple
    cell_sweep_widths: tuple
    reference_check: bool
    peers: bool
    pov_sizes: tuple


FULL = Mode("full", None, scenes.WIDTHS, 5, (360, 600, 1200, 2000, 4000), (5, 10, 20, 35, 50), 100.0, True,
            (90, 30, 10), (1200, 360), True, True, ((1200, 800), (4000, 2667)))
QUICK = Mode("quick", ("analytic", "lefka_summit"), (360, 1200), 1, (360, 720, 1200), (5, 10, 20), 50.0, False,
             (90, 30), (1200,), False, False, ((1200, 800),))


def row_of(scene, width, strategy: Strategy, timed, reference_core, values) -> dict:
    """One CSV row."""
    result = timed.result
    row = dict(scene=scene.name, width=width, height=result.camera.image_height, family=strategy.family,
               strategy=strategy.label, parameter="" if strategy.parameter is None else strategy.parameter,
               threads=strategy.threads, runs=timed.runs, core_s=timed.core, read_s=timed.read,
               render_s=timed.render, save_s=timed.save, e2e_s=timed.end_to_end,
               samples=result.samples, samples_per_column=result.samples / width,
               cells_read=result.cells_read, cells_total=result.cells_total,
               reference_core_s=reference_core, reference_over_core=reference_core / timed.core)
    row.update({key: values.get(key, float("nan")) for key in METRIC_KEYS})
    return row


def run_scene(scene, width: int, mode: Mode, log) -> list:
    """Reference, every strategy and (when asked) the reference check for one scene and width; CSV rows."""
    kwargs = scene.render_kwargs(width)
    rows = []
    default_strategy, *others = strategies()
    default = timed_render(kwargs, mode.repeats)
    reference_kwargs = dict(kwargs, sampling=api.REFERENCE_SAMPLING)
    paired = None
    if width <= PAIRED_REFERENCE_WIDTH:
        # The slowdown compares the reference with the default timed in alternation with it, both unsaved.
        paired, reference = timed_pair(kwargs, reference_kwargs, mode.repeats, save_outputs=False)
    else:
        reference = timed_render(reference_kwargs, 0)
    ref_result = reference.result
    reference_row = row_of(scene, width, Strategy("reference", "REFERENCE_SAMPLING", None, None), reference,
                           reference.core, metrics.all_metrics(ref_result, ref_result))
    if paired:
        reference_row.update(save_s=float("nan"), e2e_s=float("nan"))  # timed unsaved: no end-to-end time
    rows.append(reference_row)
    default_row = row_of(scene, width, default_strategy, default, reference.core,
                         metrics.all_metrics(default.result, ref_result))
    if paired:
        default_row["paired_default_core_s"] = paired.core
        default_row["reference_over_core"] = reference.core / paired.core
    rows.append(default_row)
    del default, paired
    for strategy in others:
        chosen = dict(kwargs, sampling=strategy.sampling, threads=strategy.threads, read=strategy.read)
        paired = None
        if strategy.family == "ablation":
            paired, timed = timed_pair(kwargs, chosen, mode.repeats)
        else:
            timed = timed_render(chosen, mode.repeats)
        row = row_of(scene, width, strategy, timed, reference.core, metrics.all_metrics(timed.result, ref_result))
        row["paired_default_core_s"] = paired.core if paired else ""
        rows.append(row)
        del timed, paired
    if mode.reference_check and width <= 1200:
        finer = timed_render(dict(kwargs, sampling=FINER_REFERENCE), 0)
        check = row_of(scene, width, Strategy("reference check", "REFERENCE vs half its steps", None, None),
                       reference, finer.core, metrics.all_metrics(ref_result, finer.result))
        rows.append(check)
    log(f"  {scene.name} {width}: reference {reference.core:.2f} s, {len(rows)} rows")
    return rows


def slope(xs, ys) -> float:
    """Log-log slope of ys against xs by least squares."""
    return float(np.polyfit(np.log(np.asarray(xs, float)), np.log(np.asarray(ys, float)), 1)[0])


def cost_growth(folder: str, scene_list: list, mode: Mode, log) -> tuple:
    """Core time against image width, reach and cell size; returns (rows, slopes)."""
    rows, slopes = [], {}
    by_name = {s.name: s for s in scene_list}
    view = by_name.get("lefka_summit") or by_name["analytic"]

    families = [("default", None)]
    if mode.sweep_paper:
        families.append(("paper growth_pixels=1", dict(PAPER, growth_pixels=1.0)))
    for family, sampling in families:
        times, samples = [], []
        for width in mode.width_sweep:
            timed = timed_render(dict(view.render_kwargs(width), sampling=sampling), mode.repeats,
                                 save_outputs=False)
            rows.append(dict(sweep="width", scene=view.name, strategy=family, x=width, core_s=timed.core,
                             samples=timed.result.samples, cells_read=timed.result.cells_read))
            times.append(timed.core)
            samples.append(timed.result.samples)
        slopes[f"core vs width ({family}, {view.name})"] = slope(mode.width_sweep, times)
        slopes[f"samples vs width ({family}, {view.name})"] = slope(mode.width_sweep, samples)
    log("  width sweep done")

    fractal = scenes.fractal_dem(folder, 1000.0 * mode.fractal_km, 30.0)
    summit = scenes.fractal_summit(fractal)
    name = f"fractal {mode.fractal_km:g} km"
    for family, sampling in (("default", None), ("default, early_exit=False", {"early_exit": False})):
        times, cells, samples = [], [], []
        for km in mode.distance_sweep_km:
            kwargs = dict(dem=fractal, observer=summit, azimuth=30.0, image_width=1200, max_distance=1000.0 * km,
                          sampling=sampling)
            timed = timed_render(kwargs, mode.repeats, save_outputs=False)
            rows.append(dict(sweep="max_distance_km", scene=f"{name}, 30 m, from its central summit",
                             strategy=family, x=km, core_s=timed.core, samples=timed.result.samples,
                             cells_read=timed.result.cells_read))
            times.append(timed.core)
            cells.append(timed.result.cells_read)
            samples.append(timed.result.samples)
        slopes[f"core vs max_distance ({family}, {name})"] = slope(mode.distance_sweep_km, times)
        slopes[f"samples vs max_distance ({family}, {name})"] = slope(mode.distance_sweep_km, samples)
    slopes[f"cells read vs max_distance ({name})"] = slope(mode.distance_sweep_km, cells)
    log("  distance sweep done")

    lefka = scenes.lefka_ori_path()
    source = lefka or by_name["analytic"].dem
    label = "lefka_summit" if lefka else "analytic"
    dems = {cell: scenes.warp_to_utm(source, os.path.join(folder, f"cells_{cell:g}m.tif"), float(cell))
            for cell in mode.cell_sweep_m}
    # A level of detail serves once its cell is no wider than a pixel's footprint. At 1200 px a pixel spans
    # 13 m at 15 km, so none serves within reach for these cells; at 360 px it spans 44 m, so the 10 m DEM
    # reads its 20 m level beyond 6.8 km and its 40 m level beyond 13.6 km (the 30 and 90 m DEMs none).
    for width in mode.cell_sweep_widths:
        times, samples = [], []
        for cell in mode.cell_sweep_m:
            dem = dems[cell]
            sweep_scene = scenes.lefka_summit(dem) if lefka else scenes.Scene(
                "analytic", "", dem, by_name["analytic"].observer, target=by_name["analytic"].target)
            timed = timed_render(sweep_scene.render_kwargs(width), mode.repeats, save_outputs=False)
            rows.append(dict(sweep=f"cell_m at {width} px", scene=f"{label} in UTM 35N",
                             strategy="default", x=cell, core_s=timed.core, samples=timed.result.samples,
                             cells_read=timed.result.cells_read))
            times.append(timed.core)
            samples.append(timed.result.samples)
        slopes[f"core vs cell size (default, {label} warped to UTM 35N, {width} px)"] = slope(mode.cell_sweep_m, times)
        slopes[f"samples vs cell size (default, {label}, {width} px)"] = slope(mode.cell_sweep_m, samples)
    log("  cell size sweep done")
    return rows, slopes


def render_window(kwargs: dict, result):
    """The DEM window (xoff, yoff, xsize, ysize) a render read, and how it was found."""
    window = result.window
    return (window.xoff, window.yoff, window.xsize, window.ysize), "the render's own window"


# Rounds of the floor and the default render timed in alternation: these cost about 0.1 s each, and this
# machine's timings of one render swing by 2x, so the medians take more rounds than elsewhere.
FLOOR_ROUNDS = 15


def touch_once_floor(scene, mode: Mode, default_core: float | None) -> dict:
    """Core time of a 4000-wide view against reading its DEM window once and writing every output once.

    The outputs are the view, distance and classes images, and the view's mask
    when the engine makes one; each is allocated and filled once with numpy.
    The floor and the default render are timed in alternation (floor, render,
    floor, render, ...), with nothing saved in between, so that both meet the
    same state of the machine; `default_core` (the scene's own timing, which
    saves GeoTIFFs between renders) is reported beside it.
    """
    kwargs = scene.render_kwargs(4000)
    result = pr.render(**kwargs)
    with_mask = getattr(result, "mask", None) is not None
    (xoff, yoff, xsize, ysize), how = render_window(kwargs, result)
    reads, writes, cores = [], [], []
    height, width = result.camera.image_height, result.camera.image_width
    cells_read = result.cells_read
    del result
    for _ in range(max(FLOOR_ROUNDS, mode.repeats)):
        started = time.perf_counter()
        dataset = gdal.Open(kwargs["dem"])
        block = dataset.GetRasterBand(1).ReadAsArray(xoff, yoff, xsize, ysize)
        reads.append(time.perf_counter() - started)
        del block, dataset
        started = time.perf_counter()
        view = np.empty((height, width), np.uint8)
        view.fill(0)
        distance = np.empty((height, width), np.float32)
        distance.fill(np.nan)
        classes = np.empty((height, width), np.uint8)
        classes.fill(0)
        if with_mask:
            mask = np.empty((height, width), np.uint8)
            mask.fill(255)
            del mask
        writes.append(time.perf_counter() - started)
        del view, distance, classes
        cores.append(pr.render(**kwargs).timings["core"])
    read, write, core = statistics.median(reads), statistics.median(writes), statistics.median(cores)
    return dict(scene=scene.name, width=width, height=height, max_distance=scene.max_distance,
                window=(xoff, yoff, xsize, ysize), window_source=how, cells=xsize * ysize,
                cells_read=cells_read, outputs="view, distance, classes" + (", mask" if with_mask else ""),
                read_s=read, write_s=write, floor_s=read + write, core_s=core,
                core_with_saves_s=default_core, ratio=core / (read + write), rounds=len(cores),
                ratio_of_minima=min(cores) / (min(reads) + min(writes)))


class LoadMonitor:
    """Samples the 1-minute load average every `every` seconds while the benchmark runs.

    Other work on the machine slows every timing; the summary reports the load so
    a run on a busy machine can be told from one on an idle machine.
    """

    def __init__(self, every: float = 10.0):
        self.samples = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(every,), daemon=True)

    def _run(self, every: float):
        while True:
            self.samples.append(os.getloadavg()[0])
            if self._stop.wait(every):
                return

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def describe(self) -> str:
        """'min / median / max' of the samples, against the number of CPUs."""
        if not self.samples:
            return "not sampled"
        median, cpus = statistics.median(self.samples), os.cpu_count() or 1
        verdict = (" - BUSY: other work shared the CPUs (the benchmark alone loads about one per CPU), so times "
                   "are inflated" if median > cpus + 0.5 else "")
        return (f"1-minute load during the run: min {min(self.samples):.2f}, median {median:.2f}, "
                f"max {max(self.samples):.2f} ({len(self.samples)} samples; {cpus} CPUs){verdict}")


def machine() -> dict:
    """nproc, CPU model, memory, load and versions."""
    model = ""
    with open("/proc/cpuinfo") as handle:
        for line in handle:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    with open("/proc/meminfo") as handle:
        memory_kb = next(int(line.split()[1]) for line in handle if line.startswith("MemTotal"))
    try:
        head = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--", "plugin", "native"],
                                    capture_output=True, text=True).stdout.strip())
    except OSError:
        head, dirty = "", False
    from perspective_relief import _core

    core_defaults = getattr(_core, "SAMPLING_DEFAULTS", None)
    return dict(nproc=os.cpu_count(), cpu=model, memory_gib=memory_kb / 2 ** 20, load=os.getloadavg(),
                sampling_defaults=dict(core_defaults) if core_defaults is not None else "not exposed",
                reference_sampling=api.REFERENCE_SAMPLING,
                python=platform.python_version(), numpy=np.__version__, gdal=gdal.__version__,
                engine=pr.__version__, git=head + (" (plugin/native modified)" if dirty else ""),
                date=datetime.datetime.now().isoformat(timespec="seconds"))


def fmt(value, digits=3) -> str:
    """A number for the tables: blank for NaN, compact otherwise."""
    if value is None or value == "" or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, (int, np.integer)):
        return str(value)
    if value == 0:
        return "0"
    if abs(value) >= 1000 or abs(value) < 1e-3:
        return f"{value:.{digits - 1}e}"
    return f"{value:.{digits}g}"


TABLE_COLUMNS = (("family", "family"), ("strategy", "strategy"), ("core ms", "core_s"), ("e2e ms", "e2e_s"),
                 ("ref/core", "reference_over_core"), ("samples/col", "samples_per_column"),
                 ("sky rms px", "skyline_rms_px"), ("sky max px", "skyline_max_px"),
                 ("class chg %", "class_change"), ("dist p95 %", "distance_rel_p95"),
                 ("shade chg %", "shade_change"))


def table_cells(row: dict) -> list:
    """The printed cells of a row: times in ms, fractions in %."""
    cells = []
    for _, key in TABLE_COLUMNS:
        value = row.get(key)
        if key in ("core_s", "e2e_s") and value != "":
            value = 1000.0 * value
        elif key in ("class_change", "distance_rel_p95", "shade_change") and isinstance(value, float):
            value = 100.0 * value
        cells.append(value if isinstance(value, str) else fmt(value))
    return cells


def text_table(headers, rows) -> str:
    """A plain aligned table."""
    widths = [max(len(str(h)), *(len(str(r[i])) for r in rows)) if rows else len(str(h))
              for i, h in enumerate(headers)]
    line = lambda cells: "  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w)
                                   for i, (c, w) in enumerate(zip(cells, widths)))
    return "\n".join([line(headers), line(["-" * w for w in widths])] + [line(r) for r in rows])


def markdown_table(headers, rows) -> str:
    """A GitHub markdown table."""
    out = ["| " + " | ".join(map(str, headers)) + " |", "|" + "---|" * len(headers)]
    out += ["| " + " | ".join(map(str, r)) + " |" for r in rows]
    return "\n".join(out)


def pareto_front(points):
    """The points (time, error) no other point beats in both, sorted by time."""
    front, best = [], math.inf
    for t, e in sorted(points):
        if e < best:
            front.append((t, e))
            best = e
    return front


STYLE = {"paper": ("tab:blue", "o"), "uniform": ("tab:orange", "s"), "default": ("tab:red", "*"),
         "ablation": ("tab:green", "^")}
NUMERIC = ("width", "height", "parameter", "threads", "runs", "core_s", "read_s", "render_s", "save_s", "e2e_s",
           "samples", "samples_per_column", "cells_read", "cells_total", "reference_core_s", "reference_over_core",
           "paired_default_core_s")
ABLATION_MARKERS = {"lod=False": "v", "early_exit=False": "^", "refine_peaks=False": "<",
                    "column_order=interleaved": ">", "threads=1": "D", "min_growth=0": "P"}
FLOORS = {"skyline_rms_px": 1e-4, "class_change": 1e-6}


def plot_panel(axis, rows, key, title):
    """Core time against one error metric for one scene and width; zero errors sit on the axis floor."""
    floor = FLOORS[key]
    for family in ("paper", "uniform"):
        points = [(r["core_s"], max(r[key], floor)) for r in rows if r["family"] == family]
        if not points:
            continue
        color, marker = STYLE[family]
        axis.scatter(*zip(*points), color=color, marker=marker, s=18, alpha=0.6)
        axis.plot(*zip(*pareto_front(points)), color=color, label=f"{family} (Pareto)")
        for r in rows:
            if r["family"] == family:
                axis.annotate(f"{r['parameter']:g}", (r["core_s"], max(r[key], floor)), fontsize=6,
                              xytext=(2, 2), textcoords="offset points", color=color)
    for r in rows:
        if r["family"] == "default":
            axis.scatter(r["core_s"], max(r[key], floor), color=STYLE["default"][0], marker="*", s=110, zorder=4,
                         label="default")
        elif r["family"] == "ablation":
            axis.scatter(r["core_s"], max(r[key], floor), color=STYLE["ablation"][0], s=28, zorder=3,
                         marker=ABLATION_MARKERS.get(r["strategy"], "x"), label=f"default, {r['strategy']}")
    for r in rows:
        if r["family"] == "reference":
            axis.axvline(r["core_s"], color="grey", linestyle="--", linewidth=1, label="reference time")
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.set_title(title, fontsize=8)
    axis.tick_params(labelsize=7)
    axis.grid(True, which="both", alpha=0.25)


def headline_of(rows: list) -> str:
    """The scene of pareto.png: the Lefka Ori summit when present, else the first scene."""
    return "lefka_summit" if any(r["scene"] == "lefka_summit" for r in rows) else rows[0]["scene"]


def plot_results(rows: list, out_dir: str, headline: tuple) -> list:
    """pareto.png for the headline scene and width, pareto_all.png for every one; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    keys = (("skyline_rms_px", "skyline RMS (px)"), ("class_change", "class-change fraction"))
    selected = [r for r in rows if (r["scene"], r["width"]) == headline]
    if selected:
        figure, axes = plt.subplots(1, 2, figsize=(12, 5))
        for axis, (key, label) in zip(axes, keys):
            plot_panel(axis, selected, key, f"{headline[0]}, {headline[1]} px wide: {label}")
            axis.set_xlabel("core time (s)", fontsize=8)
            axis.set_ylabel(label, fontsize=8)
        axes[1].legend(fontsize=7, loc="upper right")
        figure.suptitle("Run time against error (zero errors drawn at the axis floor)", fontsize=10)
        figure.tight_layout()
        paths.append(os.path.join(out_dir, "pareto.png"))
        figure.savefig(paths[-1], dpi=130)
        plt.close(figure)
    cases = sorted({(r["scene"], r["width"]) for r in rows}, key=lambda c: (c[0], c[1]))
    scene_names = sorted({c[0] for c in cases}, key=[c[0] for c in cases].index)
    widths = sorted({c[1] for c in cases})
    figure, axes = plt.subplots(len(scene_names), 2 * len(widths),
                                figsize=(3.2 * 2 * len(widths), 2.8 * len(scene_names)), squeeze=False)
    for i, name in enumerate(scene_names):
        for j, width in enumerate(widths):
            for k, (key, label) in enumerate(keys):
                axis = axes[i][2 * j + k]
                chosen = [r for r in rows if r["scene"] == name and r["width"] == width]
                if chosen:
                    plot_panel(axis, chosen, key, f"{name} {width}px: {label}")
                else:
                    axis.set_visible(False)
    handles, labels = axes[0][0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=5, fontsize=7)
    figure.supxlabel("core time (s)", fontsize=9)
    figure.tight_layout(rect=(0, 0.04, 1, 1))
    paths.append(os.path.join(out_dir, "pareto_all.png"))
    figure.savefig(paths[-1], dpi=90)
    plt.close(figure)
    return paths


def write_csv(path: str, rows: list):
    """Rows (dicts) as CSV, columns in first-seen order."""
    columns = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: str) -> list:
    """Rows written by ``write_csv`` back as dicts, numbers as floats (blank as NaN or '')."""
    rows = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            for key, value in row.items():
                if key in NUMERIC or key in METRIC_KEYS:
                    blank = "" if key in ("parameter", "paired_default_core_s") else float("nan")
                    row[key] = float(value) if value != "" else blank
            for key in ("width", "height", "threads", "runs", "cells_read", "cells_total"):
                row[key] = int(row[key])
            rows.append(row)
    return rows


def target_rows(rows: list) -> list:
    """Per scene and width: the default's errors and the reference's slowdown, each against its target."""
    out = []
    for r in rows:
        if r["family"] != "default":
            continue
        ok = lambda value, limit: "PASS" if value <= limit else "FAIL"
        out.append([r["scene"], r["width"], f"{r['skyline_rms_px']:.4f} {ok(r['skyline_rms_px'], 0.25)}",
                    f"{r['skyline_max_px']:.3f} {ok(r['skyline_max_px'], 1.0)}",
                    f"{100 * r['class_change']:.3f} % {ok(r['class_change'], 0.005)}",
                    f"{r['reference_over_core']:.1f}x "
                    f"{'PASS' if r['reference_over_core'] >= TARGETS['reference_slowdown'] else 'FAIL'}"])
    return out


DOMINANCE_KEYS = ("skyline_rms_px", "skyline_max_px", "class_change")


def dominating_rows(rows: list) -> list:
    """Paper and uniform strategies that match or beat the default on core time and on every error of
    DOMINANCE_KEYS in the same scene and width: the strategies that would put the default off the front."""
    defaults = {(r["scene"], r["width"]): r for r in rows if r["family"] == "default"}
    out = []
    for r in rows:
        d = defaults.get((r["scene"], r["width"]))
        if r["family"] not in ("paper", "uniform") or d is None:
            continue
        if r["core_s"] <= d["core_s"] and all(r[k] <= d[k] for k in DOMINANCE_KEYS):
            out.append([r["scene"], r["width"], r["strategy"], f"{1000 * r['core_s']:.1f}",
                        f"{1000 * d['core_s']:.1f}"] + [f"{r[k]:.3g} / {d[k]:.3g}" for k in DOMINANCE_KEYS])
    return out


def ablation_rows(rows: list) -> list:
    """Per scene and width, each ablation's core time relative to the default timed alternately with it."""
    defaults = {(r["scene"], r["width"]): r for r in rows if r["family"] == "default"}
    out = []
    for r in rows:
        if r["family"] == "ablation":
            d = defaults[(r["scene"], r["width"])]
            paired = r.get("paired_default_core_s") or d["core_s"]
            out.append([r["scene"], r["width"], r["strategy"], f"{1000 * r['core_s']:.1f}", f"{1000 * paired:.1f}",
                        f"{r['core_s'] / paired:.2f}",
                        f"{r['samples'] / d['samples']:.2f}", fmt(r["skyline_rms_px"]), fmt(r["skyline_max_px"]),
                        fmt(100 * r["class_change"])])
    return out


def peers_lines(report: dict) -> list:
    """Markdown lines of the peers' numbers."""
    lines = [f"View: {report['scene']}, observer {report['observer'][0]:.1f}, {report['observer'][1]:.1f} "
             f"(a cell centre), true azimuth {report['azimuth']:g} (grid bearing {report['grid_bearing']:.3f}), "
             f"{report['max_distance'] / 1000:g} km."]
    lines += [f"- {note}" for note in report["notes"]]
    horizon = report.get("horizon")
    if horizon:
        lines.append("")
        lines.append(f"r.horizon (point mode, -d -c, maxdistance {report['max_distance']:.0f}; observer cell raised "
                     f"1.5 m; ours with curvature, refraction 0, {horizon['width']} px wide; peer minus ours, "
                     f"over columns with the skyline inside the image):")
        table = []
        for tag, run in horizon["runs"].items():
            versus = run.get("vs_reference", {})
            table.append([tag, run["directions"], f"{run['seconds']:.3f}", f"{run['ratio_core']:.2f}",
                          f"{run['ratio_e2e']:.2f}", fmt(versus.get("rms_deg")), fmt(versus.get("max_deg")),
                          fmt(versus.get("mean_deg")), fmt(versus.get("rms_px")), fmt(versus.get("max_px")),
                          fmt(versus.get("mean_px"))])
        lines.append(markdown_table(["run", "azimuths", "s", "/ our core", "/ our e2e", "rms deg", "max deg",
                                     "mean deg", "rms px", "max px", "mean px"], table))
        lines.append("")
        lines.append("Numpy emulations along the same column azimuths (explaining the difference):")
        table = [[name, fmt(horizon[key]["rms_deg"]), fmt(horizon[key]["max_deg"]), fmt(horizon[key]["mean_deg"]),
                  fmt(horizon[key]["rms_px"])] for name, key in
                 (("bilinear, 0.05-cell steps, vs our reference", "emulated_bilinear_vs_ours"),
                  ("nearest cell, 1-cell steps (r.horizon's sampling), vs our reference", "emulated_nearest_vs_ours"),
                  ("nearest cell, 1-cell steps, vs r.horizon distance=1", "emulated_nearest_vs_grass"))]
        lines.append(markdown_table(["emulation", "rms deg", "max deg", "mean deg", "rms px"], table))
        lines.append(f"Our default render of that view: core {horizon['default_core_s']:.3f} s, end-to-end "
                     f"{horizon['default_e2e_s']:.3f} s. r.horizon always traces the full circle; "
                     f"'per_column' uses one azimuth per column's angle ({horizon['per_column_step']:.4f} deg).")
    pov = report.get("povray")
    if pov:
        lines.append("")
        lines.append("POV-Ray 3.7 height_field draped with the hillshade, same camera, no curvature (ours without "
                     "curvature too); skyline = first non-background row per column against our reference's "
                     "first ground row:")
        table = [[size, e["runs"], f"{e['wall_s']:.2f}", fmt(e["trace_s"]), f"{e['default_core_s']:.3f}",
                  f"{e['default_e2e_s']:.3f}", f"{e['ratio_core']:.1f}", f"{e['ratio_e2e']:.1f}",
                  fmt(e["vs_reference"]["rms_px"]), fmt(e["vs_reference"]["max_px"]),
                  fmt(e["vs_reference"]["mean_px"]), f"{100 * e['vs_reference']['within_1px']:.1f} %"]
                 for size, e in pov.items()]
        lines.append(markdown_table(["size", "runs", "POV wall s", "POV trace s", "our core s", "our e2e s",
                                     "/ our core", "/ our e2e", "rms px", "max px", "mean px", "cols within 1 px"],
                                    table))
    nviz = report.get("nviz")
    if nviz:
        lines.append("")
        verdict = "produced a render" if nviz["valid"] else "cannot run here: its image holds no render"
        seconds = nviz.get("nviz_s", float("nan"))
        lines.append(f"m.nviz.image under xvfb-run: exit {nviz['returncode']}, {seconds:.2f} s; "
                     f"image {100 * nviz['black_fraction']:.1f} % black, "
                     f"{100 * nviz['background_fraction']:.1f} % background colour: {verdict}.")
    return lines


def summary(mode: Mode, info: dict, rows: list, cost_rows: list, slopes: dict, floor: dict, peer_report,
            skipped: list, pngs: list, elapsed: float) -> str:
    """summary.md."""
    out = [f"# Perspective Relief benchmark: run time against error ({mode.name} mode)", ""]
    out += ["## Machine", "",
            f"- {info['nproc']} CPUs: {info['cpu']}; {info['memory_gib']:.1f} GiB memory; "
            f"load average at start {info['load'][0]:.2f}, {info['load'][1]:.2f}, {info['load'][2]:.2f}",
            f"- {info['load_during']}",
            f"- Python {info['python']}, numpy {info['numpy']}, GDAL {info['gdal']}; engine {info['engine']}, "
            f"git {info['git']}; {info['date']}; whole run {elapsed / 60:.1f} min",
            f"- Engine sampling defaults: {info['sampling_defaults']}; REFERENCE_SAMPLING: "
            f"{info['reference_sampling']}", ""]
    out += ["## Method", "",
            f"- Times: median of {mode.repeats} runs after a warm-up run (the warm-up's images give the metrics); "
            f"up to {PAIRED_REFERENCE_WIDTH} px the reference is timed the same way, alternately with the default "
            "and without saves (so it has no e2e time there), and reference / default divides the two medians "
            "of that pair; wider, the "
            "reference is timed on its single run against the default's median; each ablation is timed "
            "alternately with the default (A B A B ...), so that load from other work falls on both alike. "
            "core = the engine's `timings['core']`; e2e = `render()` "
            "wall time (read, hillshade, core) + `save()` of all three GeoTIFFs.",
            "- paper = exponential, step = growth_pixels x pixel angle x distance, uncapped, lod/early_exit/"
            "refine_peaks off and no growth floor (min_growth 0); uniform = constant max_step_cells steps, same "
            "switches off; default = `sampling=None`; ablations = default with one feature off.",
            "- Metrics (bench/metrics.py) against the reference of the same camera; class change counted over "
            "the union of the two renders' ground pixels.", ""]
    out += [f"- Not measured: {item}" for item in NOT_OFFERED + skipped]
    out += ["", "## Targets (engine defaults)", ""]
    out.append(markdown_table(["scene", "width", "skyline RMS px (<= 0.25)", "skyline max px (<= 1)",
                               "class change (<= 0.5 %)", "reference / default core (>= 20x)"], target_rows(rows)))
    if floor:
        verdict = "PASS" if floor["ratio"] <= TARGETS["floor_ratio"] else "FAIL"
        out += ["", f"Touch-once floor, {floor['scene']} {floor['width']} x {floor['height']} over "
                    f"{floor['max_distance'] / 1000:g} km: window {floor['window'][2]} x {floor['window'][3]} = "
                    f"{floor['cells']} cells ({floor['window_source']}; cells_read {floor['cells_read']}): "
                    f"read {1000 * floor['read_s']:.1f} ms + write outputs ({floor['outputs']}) "
                    f"{1000 * floor['write_s']:.1f} ms = "
                    f"{1000 * floor['floor_s']:.1f} ms; default core {1000 * floor['core_s']:.0f} ms (timed in "
                    f"alternation with the floor; "
                    + (f"{1000 * floor['core_with_saves_s']:.0f} ms in the scene's own rows, which save GeoTIFFs "
                       f"between renders" if floor.get("core_with_saves_s") else "no scene rows") +
                    f"); ratio of the medians of {floor['rounds']} rounds {floor['ratio']:.1f}x (target <= 3x): "
                    f"{verdict}; ratio of the fastest of each {floor['ratio_of_minima']:.1f}x."]
    beaten = dominating_rows(rows)
    out += ["", "Front check: paper or uniform strategies at least as fast as the default with no larger skyline "
                "RMS, skyline max and class change, in the same scene and width: "
                + ("none." if not beaten else f"{len(beaten)}:"), ""]
    if beaten:
        out.append(markdown_table(["scene", "width", "strategy", "core ms", "default core ms"]
                                  + [f"{k} (it / default)" for k in DOMINANCE_KEYS], beaten))
    out += ["", "## All rows", ""]
    out.append(markdown_table(["scene", "width"] + [h for h, _ in TABLE_COLUMNS],
                              [[r["scene"], r["width"]] + table_cells(r) for r in rows]))
    out += ["", "## Ablations: the default with one feature off, each timed alternately with the default", ""]
    out.append(markdown_table(["scene", "width", "ablation", "core ms", "default core ms (paired)",
                               "core / default", "samples / default", "sky rms px", "sky max px", "class chg %"],
                              ablation_rows(rows)))
    cells = sorted({(r["scene"], r["cells_read"], r["cells_total"]) for r in rows if r["family"] == "default"})
    out += ["", "## Cells read against the DEM", ""]
    out.append(markdown_table(["scene", "cells read", "DEM cells", "fraction"],
                              [[s, c, t, f"{100 * c / t:.1f} %"] for s, c, t in cells]))
    out += ["", "## Cost growth (log-log slopes of the median core time)", ""]
    out.append(markdown_table(["relation", "slope"], [[k, f"{v:.2f}"] for k, v in slopes.items()]))
    out.append("")
    out.append(markdown_table(["sweep", "scene", "strategy", "x", "core ms", "samples", "cells read"],
                              [[r["sweep"], r["scene"], r["strategy"], r["x"], f"{1000 * r['core_s']:.1f}",
                                fmt(r["samples"]), r["cells_read"]] for r in cost_rows]))
    if peer_report:
        out += ["", "## Peers", ""] + peers_lines(peer_report)
    out += ["", "## Files", ""] + [f"- {os.path.relpath(p, REPO)}" for p in pngs]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    """Run the benchmark; print the tables; write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a subset that finishes in under a minute")
    parser.add_argument("--peers", action="store_true", help="run the peers in --quick mode too")
    parser.add_argument("--replot", action="store_true", help="only redraw the PNGs from an existing bench.csv")
    parser.add_argument("--repeats", type=int, help="timed runs after the warm-up (default 5, 1 in --quick)")
    parser.add_argument("--many", action="store_true", help="only the many-viewpoints batch (bench/many.py)")
    args = parser.parse_args(argv)
    mode = QUICK if args.quick else FULL
    if args.repeats is not None:
        mode = Mode(**{**mode.__dict__, "repeats": max(1, args.repeats)})
    if args.quick and args.peers:
        mode = Mode(**{**mode.__dict__, "peers": True})
    out_dir = os.path.join(REPO, "bench", "results", "quick" if args.quick else "")
    os.makedirs(out_dir, exist_ok=True)
    if args.replot:
        rows = read_csv(os.path.join(out_dir, "bench.csv"))
        for path in plot_results(rows, out_dir, (headline_of(rows), 1200)):
            print(os.path.relpath(path, REPO))
        return 0
    started = time.perf_counter()
    log = lambda message: print(f"[{time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr, flush=True)
    if args.many or not args.quick:  # the batch of many viewpoints: bench/results/many.md
        from bench import many

        many.run(out_dir, log)
        if args.many:
            return 0
    info = machine()

    with LoadMonitor() as load, tempfile.TemporaryDirectory(prefix="perspective-bench-") as folder:
        scene_list = scenes.build_scenes(folder)
        skipped = []
        if scenes.lefka_ori_path() is None:
            skipped.append("Lefka Ori scenes: the shared DEM is absent")
        chosen = [s for s in scene_list if mode.scene_names is None or s.name in mode.scene_names]
        if len(chosen) < 2 and mode.scene_names:
            chosen += [s for s in scene_list if s.name == "jacksboro"]
        rows = []
        for scene in chosen:
            for width in mode.widths:
                rows += run_scene(scene, width, mode, log)
        by_name = {s.name: s for s in scene_list}
        floor_scene = by_name.get("lefka_summit") or by_name["analytic"]
        known = [r["core_s"] for r in rows if r["scene"] == floor_scene.name and r["width"] == 4000
                 and r["family"] == "default"]
        floor = touch_once_floor(floor_scene, mode, known[0] if known else None)
        log("  floor done")
        cost_rows, slopes = cost_growth(folder, scene_list, mode, log)
        peer_report = None
        if mode.peers:
            from bench import peers

            peer_report = peers.run_peers(folder, mode.repeats, pov_sizes=mode.pov_sizes)
            for entry in (peer_report.get("povray") or {}).values():
                kept = os.path.join(out_dir, os.path.basename(entry["png"]))
                os.replace(entry["png"], kept)
                entry["png"] = kept
            log("  peers done")

    pngs = plot_results(rows, out_dir, (headline_of(rows), 1200))
    write_csv(os.path.join(out_dir, "bench.csv"), rows)
    write_csv(os.path.join(out_dir, "cost.csv"), cost_rows)
    if peer_report:
        with open(os.path.join(out_dir, "peers.json"), "w") as handle:
            json.dump(peer_report, handle, indent=1, default=str)
    elapsed = time.perf_counter() - started
    info["load_during"] = load.describe()
    text = summary(mode, info, rows, cost_rows, slopes, floor, peer_report, skipped, pngs, elapsed)
    with open(os.path.join(out_dir, "summary.md"), "w") as handle:
        handle.write(text)

    headers = ["scene", "width"] + [h for h, _ in TABLE_COLUMNS]
    print(text_table(headers, [[r["scene"], r["width"]] + table_cells(r) for r in rows]))
    print()
    print(text_table(["scene", "width", "skyline RMS px", "skyline max px", "class change", "ref / default"],
                     target_rows(rows)))
    print()
    print(f"touch-once floor ({floor['scene']} {floor['width']}x{floor['height']}): read {1000 * floor['read_s']:.1f}"
          f" ms + write {1000 * floor['write_s']:.1f} ms; core {1000 * floor['core_s']:.0f} ms; "
          f"ratio {floor['ratio']:.1f}x (of the fastest runs {floor['ratio_of_minima']:.1f}x)")
    for key, value in slopes.items():
        print(f"slope {key}: {value:.2f}")
    if peer_report:
        print()
        print("\n".join(peers_lines(peer_report)))
    print(f"\nresults in {os.path.relpath(out_dir, REPO)}/ ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
