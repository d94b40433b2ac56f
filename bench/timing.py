"""Timed renders: a warm-up, then the median of repeated runs, core and end-to-end apart.

End-to-end is the wall time of ``render`` (DEM window read, hillshade, core,
metadata) plus that of ``save`` writing all three GeoTIFFs into a temporary
folder. Core is the engine's own ``timings['core']``; read is ``timings['read']``.
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from dataclasses import dataclass

import perspective_relief as pr


@dataclass
class Timed:
    """A render's first result (the warm-up, kept for its images) and the medians of the timed runs."""

    result: object
    runs: int
    core: float
    read: float
    render: float
    save: float
    end_to_end: float
    core_all: list


def timed_render(kwargs: dict, repeats: int, *, save_outputs: bool = True) -> Timed:
    """Render once to warm up (the result is kept), then `repeats` more times; medians of those.

    With `repeats` 0 the warm-up run itself is timed.
    """
    with tempfile.TemporaryDirectory(prefix="bench-save-") as folder:
        targets = {name: os.path.join(folder, f"{name}.tif") for name in ("view", "distance", "classes")}

        def once():
            started = time.perf_counter()
            result = pr.render(**kwargs)
            rendered = time.perf_counter()
            if save_outputs:
                pr.save(result, **targets)
            finished = time.perf_counter()
            return result, rendered - started, finished - rendered

        first, first_render, first_save = once()
        samples = [(first.timings["core"], first.timings["read"], first_render, first_save)]
        if repeats > 0:
            samples = []
            for _ in range(repeats):
                result, render_s, save_s = once()
                samples.append((result.timings["core"], result.timings["read"], render_s, save_s))
                del result
    core, read, render_s, save_s = (statistics.median(column) for column in zip(*samples))
    return Timed(first, len(samples), core, read, render_s, save_s,
                 statistics.median(s[2] + s[3] for s in samples), [s[0] for s in samples])
