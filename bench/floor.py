"""The touch-once floor: the least any renderer must do for a view (read its DEM window once,
write each output once), timed in alternation with the engine's render of the same view.
"""
from __future__ import annotations

import statistics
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
