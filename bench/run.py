"""Benchmark run time against error.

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

The parts, by what they do: ``strategies`` (what is compared, the targets, the modes),
``sweeps`` (the runs and the cost growth), ``floor`` (the touch-once floor), ``machine``
(the machine and its load), ``report`` (tables, CSV, summary.md), ``plots``, with
``scenes``, ``metrics``, ``timing`` and ``peers`` beside them.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLUGIN_ROOT = os.path.join(REPO, "build", "qgis-plugins")


def _load_parts():
    """Put the repository and the built plugin on sys.path; False when the plugin is not built."""
    if not os.path.isdir(os.path.join(PLUGIN_ROOT, "perspective_relief")):
        return False
    for path in (PLUGIN_ROOT, REPO):
        if path not in sys.path:
            sys.path.insert(0, path)
    return True


def main(argv=None) -> int:
    """Run the benchmark; print the tables; write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a subset that finishes in under a minute")
    parser.add_argument("--peers", action="store_true", help="run the peers in --quick mode too")
    parser.add_argument("--replot", action="store_true", help="only redraw the PNGs from an existing bench.csv")
    parser.add_argument("--repeats", type=int, help="timed runs after the warm-up (default 5, 1 in --quick)")
    parser.add_argument("--many", action="store_true", help="only the many-viewpoints batch (bench/many.py)")
    args = parser.parse_args(argv)
    if not _load_parts():
        print(f"{PLUGIN_ROOT}/perspective_relief is missing: run `make plugin` first", file=sys.stderr)
        return 1
    from bench import peers, scenes
    from bench.floor import touch_once_floor_apart
    from bench.machine import LoadMonitor, machine
    from bench.plots import headline_of, plot_results
    from bench.report import TABLE_COLUMNS, peers_lines, read_csv, summary, table_cells, target_rows, text_table, write_csv
    from bench.strategies import FULL, QUICK, Mode
    from bench.sweeps import cost_growth, run_scene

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
        floor = touch_once_floor_apart(folder, floor_scene.name, mode.repeats, known[0] if known else None,
                                       [PLUGIN_ROOT, REPO])
        log("  floor done")
        cost_rows, slopes = cost_growth(folder, scene_list, mode, log)
        peer_report = None
        if mode.peers:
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
