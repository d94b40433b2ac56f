"""Load through QGIS: 50 runs of processing.run in one process keep memory flat,
and each gives the render it gives alone."""
import math

import numpy as np
from osgeo import gdal

from tests.memory import rss
from tests.qgis import terrain

RUNS = 50
RSS_MARGIN = 20 * 2 ** 20  # bytes the last ten runs' peak may exceed the first ten's


def parameters(k, folder):
    """The k-th viewpoint: observers on a circle around the DEM's centre, looking about."""
    angle = 2.4 * k
    x = terrain.WEST + terrain.SIZE * terrain.CELL * (0.5 + 0.3 * math.sin(angle))
    y = terrain.SOUTH + terrain.SIZE * terrain.CELL * (0.5 + 0.3 * math.cos(angle))
    return {"OBSERVER": terrain.point_arg(x, y, terrain.EPSG), "AZIMUTH": (137.5 * k) % 360.0,
            "IMAGE_WIDTH": 150, "MAX_DISTANCE": 6000.0, "OBSERVER_HEIGHT": 5.0,
            "OUTPUT_VIEW": str(folder / f"view_{k % 2}.tif"), "OUTPUT_DISTANCE": str(folder / f"distance_{k % 2}.tif"),
            "OUTPUT_CLASSES": str(folder / f"classes_{k % 2}.tif")}


def read(path):
    dataset = gdal.Open(path)
    return dataset.GetRasterBand(1).ReadAsArray()


def test_fifty_processing_runs_keep_memory_flat(qgis_app, tmp_path):
    """Each new observer's frame CRS and transformers are kept (frames.py's caches, 128 of each, about half
    a MB an observer), which a fresh process fills over its first renders (+22 MB over 50 observers); so
    130 other observers are rendered first, and the 50 measured, all new, meet the caches full: each
    evicts one, and what grows is what a render leaves behind."""
    import perspective_relief as pr
    import processing
    from perspective_relief import frames

    dem = str(terrain.ridge_dem(tmp_path / "ridge.tif"))
    warm = frames.transformer.cache_info().maxsize + 2
    for k in range(1000, 1000 + warm):
        observer = parameters(k, tmp_path)["OBSERVER"].split(" ")[0]
        pr.render(dem, tuple(float(v) for v in observer.split(",")), azimuth=0.0, image_width=60,
                  max_distance=2000.0, outputs=("classes",))
    assert frames.transformer.cache_info().currsize == frames.transformer.cache_info().maxsize
    sizes, views = [], {}
    for k in range(RUNS):
        results = processing.run("perspective:render", {"DEM": dem, **parameters(k, tmp_path)})
        if k in (0, 25, 49):
            views[k] = (read(results["OUTPUT_VIEW"]), read(results["OUTPUT_DISTANCE"]))
        sizes.append(rss())
    first, last = max(sizes[:10]), max(sizes[-10:])
    assert last <= first + RSS_MARGIN, f"peak RSS grew from {first / 2**20:.1f} MB to {last / 2**20:.1f} MB"
    # Each of those runs again, alone, gives the same images (bit for bit: the same build and inputs).
    alone = tmp_path / "alone"
    alone.mkdir()
    for k, (view, distance) in views.items():
        again = processing.run("perspective:render", {"DEM": dem, **parameters(k, alone)})
        np.testing.assert_array_equal(read(again["OUTPUT_VIEW"]), view)
        np.testing.assert_array_equal(read(again["OUTPUT_DISTANCE"]), distance)
