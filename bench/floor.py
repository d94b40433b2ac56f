"""The touch-once floor: the least any renderer must do for a view (read its DEM window once,
write each output once), timed in alternation with the engine's render of the same view.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np
import perspective_relief as pr
from osgeo import gdal

from bench.strategies import Mode

gdal.UseExceptions()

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


# A process of its own for the floor: after the scenes' hundreds of renders, glibc keeps the MB they
# freed, so the floor's outputs, filled in pages already there, took 2.5 ms instead of 7.5 (a ratio of
# 4.1 instead of 2.8); in a fresh process both the floor's and the render's outputs meet fresh pages.
CHILD = """
import json, sys
sys.path[:0] = {paths!r}
from bench import scenes
from bench.floor import touch_once_floor

class Mode:
    repeats = {repeats!r}

scene, = scenes.build_scenes({folder!r}, [{name!r}])
print(json.dumps(touch_once_floor(scene, Mode(), {default_core!r})))
"""


def touch_once_floor_apart(folder: str, scene_name: str, repeats: int, default_core: float | None,
                           paths: list) -> dict:
    """touch_once_floor of scene `scene_name` (its DEMs written into `folder`) in a process of its own,
    with `paths` first on its sys.path (the built plugin and the repository)."""
    code = CHILD.format(paths=list(paths), repeats=repeats, folder=folder, name=scene_name, default_core=default_core)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False,
                          env=dict(os.environ))
    if done.returncode != 0:
        raise RuntimeError(f"the touch-once floor failed: {done.stderr[-2000:]}")
    found = json.loads(done.stdout.strip().splitlines()[-1])
    found["window"] = tuple(found["window"])
    return found
