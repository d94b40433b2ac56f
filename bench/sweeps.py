"""The benchmark's runs: every strategy of a scene and width against its reference (one CSV
row each), and the cost growth, the log-log slopes of core time against image width,
reach and DEM cell size.
"""
from __future__ import annotations

import os

import numpy as np
from perspective_relief import api

from bench import metrics, scenes
from bench.strategies import FINER_REFERENCE, METRIC_KEYS, PAIRED_REFERENCE_WIDTH, PAPER, Mode, Strategy, strategies
from bench.timing import timed_pair, timed_render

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
