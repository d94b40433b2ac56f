"""The benchmark's tables and text: numbers formatted for tables, the CSV files, the target,
front and ablation tables, the peers' lines and summary.md.
"""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from bench.strategies import METRIC_KEYS, NOT_OFFERED, PAIRED_REFERENCE_WIDTH, TARGETS, Mode

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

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


NUMERIC = ("width", "height", "parameter", "threads", "runs", "core_s", "read_s", "render_s", "save_s", "e2e_s",
           "samples", "samples_per_column", "cells_read", "cells_total", "reference_core_s", "reference_over_core",
           "paired_default_core_s")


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
