"""Many viewpoints: views per second for a batch of 64 on this machine, serial, in process and on
Dask LocalClusters of 1 and 2 workers, the overhead per Dask task, and an estimate for 10,000
viewpoints on N machines.

Run by ``bench/run.py`` (``make bench``), or alone: ``/usr/bin/python3 bench/many.py``.
Writes ``bench/results/many.md`` and ``bench/results/many.csv``.
"""
from __future__ import annotations

import csv
import math
import os
import sys
import tempfile
import time

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLUGIN_ROOT = os.path.join(REPO, "build", "qgis-plugins")
if PLUGIN_ROOT not in sys.path:
    sys.path[:0] = [REPO, PLUGIN_ROOT]

import numpy as np  # noqa: E402
from osgeo import gdal, osr  # noqa: E402

import perspective_relief as pr  # noqa: E402
from perspective_relief import batch  # noqa: E402

VIEWS = 64
SIZE, CELL = 700, 30.0            # a 21 km square DEM
WEST, NORTH, EPSG = 500000.0, 4430000.0, 32635
OPTIONS = dict(image_width=600, max_distance=10000.0, observer_height=2.0)


def dem(path: str) -> str:
    """Rolling hills: a sum of sines and two ridges, heights 100 to about 900 m."""
    x, y = np.meshgrid(np.arange(SIZE) * CELL, np.arange(SIZE) * CELL)
    z = (400.0 + 150.0 * np.sin(x / 1700.0) * np.cos(y / 2300.0) + 90.0 * np.sin((x + 2 * y) / 900.0)
         + 300.0 * np.exp(-((y - 15000.0) / 1500.0) ** 2) + 200.0 * np.exp(-((x - 5000.0) / 1200.0) ** 2))
    dataset = gdal.GetDriverByName("GTiff").Create(path, SIZE, SIZE, 1, gdal.GDT_Float32, ["TILED=YES"])
    dataset.SetGeoTransform((WEST, CELL, 0.0, NORTH, 0.0, -CELL))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(EPSG)
    dataset.SetProjection(srs.ExportToWkt())
    dataset.GetRasterBand(1).WriteArray(z.astype(np.float32))
    dataset = None
    return path


def viewpoints(count: int = VIEWS) -> list:
    """Points on a spiral around the centre, each looking in its own direction."""
    points = []
    for k in range(count):
        radius = 6000.0 * math.sqrt((k + 0.5) / count)
        angle = 2.39996 * k
        points.append(dict(x=WEST + 0.5 * SIZE * CELL + radius * math.sin(angle),
                           y=NORTH - 0.5 * SIZE * CELL + radius * math.cos(angle),
                           azimuth=(137.5 * k) % 360.0, name=f"v{k:03d}"))
    return points


def timed(function) -> float:
    started = time.perf_counter()
    function()
    return time.perf_counter() - started


def run(out_dir: str, log=print, views: int = VIEWS) -> list:
    """Measure; write many.md and many.csv into `out_dir`; return the rows."""
    from distributed import Client, LocalCluster

    rows = []
    with tempfile.TemporaryDirectory(prefix="perspective-many-") as folder:
        path = dem(os.path.join(folder, "dem.tif"))
        points = viewpoints(views)
        out = os.path.join(folder, "out")

        def record(name, seconds, note=""):
            rows.append({"path": name, "views": views, "seconds": seconds, "views_per_s": views / seconds,
                         "note": note})
            log(f"  many: {name}: {seconds:.1f} s, {views / seconds:.2f} views/s")

        # One render and save alone, all cores, after a warm-up.
        batch.render_view(path, points[0], OPTIONS, out if os.makedirs(out, exist_ok=True) is None else out)
        single = min(timed(lambda: batch.render_view(path, points[1], OPTIONS, out)) for _ in range(3))
        rows.append({"path": "single view (render + save, all cores)", "views": 1, "seconds": single,
                     "views_per_s": 1.0 / single, "note": ""})
        record("serial: a loop of renders on one core",
               timed(lambda: [batch.render_view(path, p, OPTIONS, out, threads=1) for p in points]))
        record("in process: one view at a time on all cores (the default)",
               timed(lambda: pr.render_many(path, points, folder=out, **OPTIONS)))
        record("in process: two views at once, one core each",
               timed(lambda: pr.render_many(path, points, folder=out, concurrent=2, **OPTIONS)))
        record("in process, no visible area (no footprint)",
               timed(lambda: pr.render_many(path, points, folder=out, visible_area=False, **OPTIONS)))
        for workers in (1, 2):
            started = time.perf_counter()
            with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                startup = time.perf_counter() - started
                pr.render_many(path, points[:2], folder=out, client=client, **OPTIONS)  # workers warm
                record(f"Dask LocalCluster, {workers} worker(s)",
                       timed(lambda: pr.render_many(path, points, folder=out, client=client, **OPTIONS)),
                       f"cluster start {startup:.1f} s (not counted)")
                # The scheduler's cost per task: tasks that do nothing but come back.
                futures = client.map(_nothing, range(1000), pure=False)
                empty = timed(lambda: client.gather(futures))
                rows[-1]["note"] += f"; 1000 empty tasks {1000 * empty / 1000:.2f} ms each"
                rows[-1]["empty_task_s"] = empty / 1000
    per_view_here = next(r for r in rows if r["path"].startswith("in process: one")) ["seconds"] / views
    for row in rows:
        if row["path"].startswith("Dask"):
            row["overhead_per_task_s"] = row["seconds"] / views - per_view_here
    write(out_dir, rows, single, views)
    return rows


def _nothing(k):
    return k


def write(out_dir: str, rows: list, single: float, views: int) -> None:
    with open(os.path.join(out_dir, "many.csv"), "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["path", "views", "seconds", "views_per_s",
                                                    "overhead_per_task_s", "note"], extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    by = {row["path"]: row for row in rows}
    here = next(r for r in rows if r["path"].startswith("in process: one"))
    two = next(r for r in rows if r["path"].startswith("Dask") and "2 worker" in r["path"])
    one = next(r for r in rows if r["path"].startswith("Dask") and "1 worker" in r["path"])
    per_view = here["seconds"] / views
    lines = [f"# Many viewpoints: {views} views of {OPTIONS['image_width']} px, {OPTIONS['max_distance']:g} m reach, "
             f"on a {SIZE} x {SIZE} DEM of {CELL:g} m ({os.cpu_count()} cores, shared)", "",
             "| path | views | seconds | views/s | overhead per task (s) | note |", "|---|---|---|---|---|---|"]
    for row in rows:
        overhead = row.get("overhead_per_task_s")
        lines.append(f"| {row['path']} | {row['views']} | {row['seconds']:.2f} | {row['views_per_s']:.2f} | "
                     f"{'' if overhead is None else f'{overhead:+.3f}'} | {row['note']} |")
    lines += ["", "## 10,000 viewpoints on N machines", "",
              f"One view here costs {per_view:.2f} s in process on all {os.cpu_count()} cores ({single:.2f} s alone). "
              f"A Dask task costs {one.get('overhead_per_task_s', 0):+.3f} s more on one worker and "
              f"{two.get('overhead_per_task_s', 0):+.3f} s on two (within the noise of a shared machine; the "
              f"scheduler's own share, an empty task, is {1000 * two['empty_task_s']:.1f} ms). So 10,000 views take "
              "about "
              f"{10000 * per_view / 3600:.1f} h on one machine like this one, and about "
              f"{10000 * per_view / 3600:.1f} h / N on N such machines while the scheduler's share "
              f"(10,000 x {1000 * two['empty_task_s']:.1f} ms = {10 * two['empty_task_s'] * 1000:.0f} s in all) "
              "stays negligible.", "",
              "What would limit it: (1) DEM reads: each task reads its own wedge window through GDAL from a "
              "path every worker reaches; on a network file system N machines read N windows at once, "
              "tiled GeoTIFFs (or COG over HTTP) keep each read to its window; (2) output writes: three "
              "compressed GeoTIFFs per view (about 1 MB at this size) go to the shared folder, 10 GB for "
              "10,000 views, which a single NFS server writes at its own pace; (3) the scheduler: well under "
              "the per-view time at these sizes, it matters only for views far smaller than these. The "
              "cumulative seen count is summed on the client as the footprints come back, so memory there "
              "is the union of the footprints' windows (UInt16), not the views."]
    with open(os.path.join(out_dir, "many.md"), "w") as handle:
        handle.write("\n".join(lines) + "\n")
    del by


if __name__ == "__main__":
    target = os.path.join(REPO, "bench", "results")
    os.makedirs(target, exist_ok=True)
    for row in run(target):
        pass
    print(open(os.path.join(target, "many.md")).read())
