"""What the benchmark ran on: the machine, the versions and the load while it ran.
"""
from __future__ import annotations

import datetime
import os
import platform
import statistics
import subprocess
import threading

import numpy as np
import perspective_relief as pr
from osgeo import gdal
from perspective_relief import api

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

class LoadMonitor:
    """Samples the 1-minute load average every `every` seconds while the benchmark runs.

    Other work on the machine slows every timing; the summary reports the load so
    a run on a busy machine can be told from one on an idle machine.
    """

    def __init__(self, every: float = 10.0):
        self.samples = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(every,), daemon=True)

    def _run(self, every: float):
        while True:
            self.samples.append(os.getloadavg()[0])
            if self._stop.wait(every):
                return

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()

    def describe(self) -> str:
        """'min / median / max' of the samples, against the number of CPUs."""
        if not self.samples:
            return "not sampled"
        median, cpus = statistics.median(self.samples), os.cpu_count() or 1
        verdict = (" - BUSY: other work shared the CPUs (the benchmark alone loads about one per CPU), so times "
                   "are inflated" if median > cpus + 0.5 else "")
        return (f"1-minute load during the run: min {min(self.samples):.2f}, median {median:.2f}, "
                f"max {max(self.samples):.2f} ({len(self.samples)} samples; {cpus} CPUs){verdict}")


def machine() -> dict:
    """nproc, CPU model, memory, load and versions."""
    model = ""
    with open("/proc/cpuinfo") as handle:
        for line in handle:
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    with open("/proc/meminfo") as handle:
        memory_kb = next(int(line.split()[1]) for line in handle if line.startswith("MemTotal"))
    try:
        head = subprocess.run(["git", "-C", REPO, "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True).stdout.strip()
        dirty = bool(subprocess.run(["git", "-C", REPO, "status", "--porcelain", "--", "plugin", "native"],
                                    capture_output=True, text=True).stdout.strip())
    except OSError:
        head, dirty = "", False
    from perspective_relief import _core

    core_defaults = getattr(_core, "SAMPLING_DEFAULTS", None)
    return dict(nproc=os.cpu_count(), cpu=model, memory_gib=memory_kb / 2 ** 20, load=os.getloadavg(),
                sampling_defaults=dict(core_defaults) if core_defaults is not None else "not exposed",
                reference_sampling=api.REFERENCE_SAMPLING,
                python=platform.python_version(), numpy=np.__version__, gdal=gdal.__version__,
                engine=pr.__version__, git=head + (" (plugin/native modified)" if dirty else ""),
                date=datetime.datetime.now().isoformat(timespec="seconds"))
