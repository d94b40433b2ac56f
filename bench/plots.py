"""The benchmark's plots: core time against the skyline error and the class change, with each
family's Pareto front (pareto.png for the headline scene, pareto_all.png for every one).
"""
from __future__ import annotations

import math
import os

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
