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


class _Runner:
    """Renders one configuration and keeps its per-run times; the first run is the warm-up."""

    def __init__(self, kwargs: dict, folder: str, save_outputs: bool):
        self.kwargs = kwargs
        self.save_outputs = save_outputs
        self.targets = {name: os.path.join(folder, f"{name}.tif") for name in ("view", "distance", "classes")}
        self.first = None
        self.samples = []

    def once(self):
        started = time.perf_counter()
        result = pr.render(**self.kwargs)
        rendered = time.perf_counter()
        if self.save_outputs:
            pr.save(result, **self.targets)
        finished = time.perf_counter()
        sample = (result.timings["core"], result.timings["read"], rendered - started, finished - rendered)
        if self.first is None:
            self.first, self.warm_up = result, sample
        else:
            self.samples.append(sample)

    def timed(self) -> Timed:
        samples = self.samples or [self.warm_up]
        core, read, render_s, save_s = (statistics.median(column) for column in zip(*samples))
        return Timed(self.first, len(samples), core, read, render_s, save_s,
                     statistics.median(s[2] + s[3] for s in samples), [s[0] for s in samples])


def timed_render(kwargs: dict, repeats: int, *, save_outputs: bool = True) -> Timed:
    """Render once to warm up (the result is kept), then `repeats` more times; medians of those.

    With `repeats` 0 the warm-up run itself is timed.
    """
    with tempfile.TemporaryDirectory(prefix="bench-save-") as folder:
        runner = _Runner(kwargs, folder, save_outputs)
        for _ in range(1 + repeats):
            runner.once()
    return runner.timed()


def timed_pair(first: dict, second: dict, repeats: int, *, save_outputs: bool = True) -> tuple:
    """Two configurations timed in alternation (A B A B ...) after a warm-up of each.

    Load from other work on the machine then falls on both alike, so the ratio
    of their medians is fairer than that of two runs made minutes apart.
    """
    with tempfile.TemporaryDirectory(prefix="bench-save-") as folder:
        runners = (_Runner(first, os.path.join(folder, "a"), save_outputs),
                   _Runner(second, os.path.join(folder, "b"), save_outputs))
        for name in ("a", "b"):
            os.makedirs(os.path.join(folder, name))
        for _ in range(1 + repeats):
            for runner in runners:
                runner.once()
    return runners[0].timed(), runners[1].timed()
