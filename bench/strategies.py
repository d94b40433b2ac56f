"""What the benchmark compares and how much of it runs: the sampling strategies (the paper's
plain exponential steps, uniform steps, the engine's defaults and its ablations), the
targets the defaults must meet, and the full and quick modes.
"""
from __future__ import annotations

from dataclasses import dataclass

from perspective_relief import api

from bench import scenes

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
# Coarser levels sooner: level k read from where its cell spans 2 or 3 pixels, not 1 (the fine sweep
# measures them on 10 and 5 m DEMs; here, on the coarse DEMs of the scenes).
ABLATIONS += (("lod_pixels=2", {"lod_pixels": 2.0}), ("lod_pixels=3", {"lod_pixels": 3.0}))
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
