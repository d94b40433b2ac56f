"""Load: 50 renders and saves in one process, over different viewpoints.

Memory must level off (no leak per render), and every render must be the one
a fresh process makes of the same viewpoint.
"""
import hashlib
import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import perspective_relief as pr
from tests.rasters import write_geotiff
from tests.memory import rss

UTM = 32635
CELL = 30.0
N = 801                       # a 24 km square
ORIGIN = (500000.0, 3900000.0)  # its centre
RENDERS = 50
RSS_MARGIN = 20 * 2 ** 20     # bytes the last ten renders' peak may exceed the first ten's
KWARGS = dict(image_width=400, max_distance=10000.0, observer_height=10.0)


def viewpoint(k):
    """The k-th observer (on a spiral around the centre, within 6 km) and azimuth."""
    angle = 2.4 * k  # radians: the golden angle, near enough, spreads the points
    radius = 6000.0 * math.sqrt((k + 0.5) / RENDERS)
    observer = (ORIGIN[0] + radius * math.sin(angle), ORIGIN[1] + radius * math.cos(angle))
    return observer, (137.5 * k) % 360.0


def fingerprint(result):
    """sha256 of every output array, and of the skyline."""
    return {name: hashlib.sha256(getattr(result, name).tobytes()).hexdigest()
            for name in ("view", "distance", "classes", "mask", "skyline")}


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    x = (np.arange(N) - N // 2) * CELL
    xx, yy = np.meshgrid(x, -x)
    rng = np.random.default_rng(50)
    z = 200.0 + 0.01 * xx
    for _ in range(25):
        cx, cy = rng.uniform(-12000, 12000, 2)
        sigma, height = rng.uniform(300, 2000), rng.uniform(-100, 600)
        z = z + height * np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * sigma ** 2))
    geotransform = (ORIGIN[0] - N / 2 * CELL, CELL, 0.0, ORIGIN[1] + N / 2 * CELL, 0.0, -CELL)
    return str(write_geotiff(tmp_path_factory.mktemp("load") / "dem.tif", z.astype(np.float32), geotransform, UTM))


FRESH = textwrap.dedent("""
    import hashlib, sys
    sys.path.insert(0, {plugin_dir!r})
    import perspective_relief as pr
    for observer, azimuth in {viewpoints!r}:
        result = pr.render({dem!r}, observer, azimuth=azimuth, **{kwargs!r})
        print(repr({{name: hashlib.sha256(getattr(result, name).tobytes()).hexdigest()
                     for name in ("view", "distance", "classes", "mask", "skyline")}}))
""")


def test_fifty_renders_level_off_in_memory_and_match_fresh_processes(dem, tmp_path):
    outputs = {name: str(tmp_path / f"{name}.tif") for name in ("view", "distance", "classes")}
    sizes, prints = [], []
    for k in range(RENDERS):
        observer, azimuth = viewpoint(k)
        result = pr.render(dem, observer, azimuth=azimuth, **KWARGS)
        written = pr.save(result, **outputs)
        assert sorted(written) == sorted(outputs)
        prints.append(fingerprint(result))
        del result
        sizes.append(rss())
    first, last = max(sizes[:10]), max(sizes[-10:])
    assert last <= first + RSS_MARGIN, f"peak RSS grew from {first / 2**20:.1f} MB to {last / 2**20:.1f} MB"
    # Each output and the .aux.xml holding its film CRS: nothing left behind by fifty rewrites.
    assert sorted(os.listdir(tmp_path)) == sorted(os.path.basename(p) + suffix for p in outputs.values()
                                                  for suffix in ("", ".aux.xml"))
    assert len({p["view"] for p in prints}) == RENDERS  # fifty different views

    chosen = [0, 24, 49]
    code = FRESH.format(plugin_dir=os.path.dirname(os.path.dirname(pr.__file__)),
                        viewpoints=[viewpoint(k) for k in chosen], dem=dem, kwargs=KWARGS)
    child = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert child.returncode == 0, child.stderr[-2000:]
    fresh = [eval(line) for line in child.stdout.splitlines()]
    assert fresh == [prints[k] for k in chosen]
