"""Synthetic scenes with known geometry for the wireline and terrain-change tests.

A plain at 100 m in UTM zone 35N (EPSG:32635) on 20 m cells, the observer on it
1.5 m above the ground, looking north. Across the view, 2 km north of the
observer, runs a straight east-west ridge of triangular profile: 60 m high at a
crest that lies on a row of cell centres, so the bilinear surface is exactly
the triangle, and 300 m wide on either side. GDAL, numpy and pyproj only.
"""
import math

import numpy as np
from pyproj import Transformer

from tests.rasters import write_geotiff

EPSG = 32635
CELL = 20.0
PLAIN = 100.0
OBSERVER = (500010.0, 4420010.0)       # a cell centre
RIDGE_DISTANCE = 2000.0                # north of the observer, UTM metres
RIDGE_HEIGHT = 60.0
RIDGE_HALF_WIDTH = 300.0
WEST = OBSERVER[0] - 3010.0
NORTH = OBSERVER[1] + 6010.0
COLS = 301
ROWS = 326                             # down to 500 m south of the observer
GEOTRANSFORM = (WEST, CELL, 0.0, NORTH, 0.0, -CELL)
CREST_Y = OBSERVER[1] + RIDGE_DISTANCE


def centres():
    x = WEST + (np.arange(COLS) + 0.5) * CELL
    y = NORTH - (np.arange(ROWS) + 0.5) * CELL
    return np.meshgrid(x, y)


def plain_heights():
    gx, gy = centres()
    return np.full(gx.shape, PLAIN)


def ridge_heights():
    gx, gy = centres()
    return PLAIN + RIDGE_HEIGHT * np.maximum(0.0, 1.0 - np.abs(gy - CREST_Y) / RIDGE_HALF_WIDTH)


def write(path, heights):
    return write_geotiff(path, np.asarray(heights, dtype=np.float32), GEOTRANSFORM, EPSG)


def render(dem, out_dir, name, *, focal_length=100.0, image_width=1200, max_distance=6000.0, azimuth=0.0,
           curvature=True, refraction=0.13, observer_height=1.5, observer=OBSERVER):
    """Render `dem` with the API and save its distance (and view) raster; returns (distance path, view path)."""
    import perspective_relief as pr

    result = pr.render(str(dem), observer, azimuth=azimuth, focal_length=focal_length, image_width=image_width,
                       max_distance=max_distance, curvature=curvature, refraction=refraction,
                       observer_height=observer_height, outputs=("view", "distance"))
    distance = out_dir / f"{name}_distance.tif"
    view = out_dir / f"{name}_view.tif"
    pr.save(result, distance=str(distance), view=str(view))
    return distance, view


def lonlat(x, y):
    return Transformer.from_crs(EPSG, 4326, always_xy=True).transform(x, y)


def crest_on_azimuth(camera, azimuth_deg):
    """Frame distance along `azimuth_deg` from the observer to the ridge crest (UTM y = CREST_Y), by bisection."""
    lo, hi = 0.5 * RIDGE_DISTANCE, 2.0 * RIDGE_DISTANCE
    s, c = math.sin(math.radians(azimuth_deg)), math.cos(math.radians(azimuth_deg))
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        _, y = camera.from_frame(mid * s, mid * c)
        lo, hi = (mid, hi) if y < CREST_Y else (lo, mid)
    return 0.5 * (lo + hi)


MOUND_CENTRE = (OBSERVER[0] + 50.0, OBSERVER[1] + 1000.0)
MOUND_HEIGHT = 40.0
MOUND_RADIUS = 150.0
PIT_CENTRE = (OBSERVER[0] - 150.0, CREST_Y)
PIT_DEPTH = 40.0
PIT_RADIUS = 120.0


def bump(x, y, centre, height, radius):
    """A smooth bump of compact support: height (1 - (r / radius)^2)^2 within radius, 0 beyond."""
    r2 = ((np.asarray(x) - centre[0]) ** 2 + (np.asarray(y) - centre[1]) ** 2) / radius ** 2
    return height * np.where(r2 < 1.0, (1.0 - r2) ** 2, 0.0)


def mound(x, y):
    return bump(x, y, MOUND_CENTRE, MOUND_HEIGHT, MOUND_RADIUS)


def pit(x, y):
    return bump(x, y, PIT_CENTRE, PIT_DEPTH, PIT_RADIUS)


def with_mound():
    gx, gy = centres()
    return ridge_heights() + mound(gx, gy)


def with_pit():
    gx, gy = centres()
    return ridge_heights() - pit(gx, gy)
