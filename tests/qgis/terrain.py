"""A synthetic projected DEM for the Processing and qgis_process tests, and the
point strings QGIS takes.

The DEM is 300 x 300 cells of 30 m in UTM zone 35N (EPSG:32635), 9 km square
near 27.05 E, 39.9 N: a plain at 200 m, an east-west ridge up to about 800 m
across the north third and a round hill south-west of the centre. The observer
stands on the plain near the south edge and looks north at the ridge, so a view
holds sky, the plain in the foreground, the hill and the ridge: several distance
classes and a skyline that varies along the image. GDAL, numpy and pyproj only.
"""
import numpy as np
from pyproj import Transformer

from tests.rasters import write_geotiff

EPSG = 32635
CELL = 30.0
SIZE = 300
WEST, SOUTH = 500000.0, 4420000.0
NORTH = SOUTH + SIZE * CELL
GEOTRANSFORM = (WEST, CELL, 0.0, NORTH, 0.0, -CELL)
NODATA = -9999.0

# Observer on the plain, 1.35 km north of the south edge; target on the ridge crest.
OBSERVER = (WEST + 0.5 * SIZE * CELL, SOUTH + 0.15 * SIZE * CELL)
TARGET = (WEST + 0.5 * SIZE * CELL, SOUTH + 0.7 * SIZE * CELL)

_TO_LONLAT = Transformer.from_crs(EPSG, 4326, always_xy=True)


def heights():
    """The DEM's heights, float32, row 0 at the north edge."""
    x = WEST + (np.arange(SIZE) + 0.5) * CELL
    y = NORTH - (np.arange(SIZE) + 0.5) * CELL
    gx, gy = np.meshgrid(x, y)
    cx, cy = WEST + 0.5 * SIZE * CELL, SOUTH + 0.7 * SIZE * CELL
    ridge = 600.0 * np.exp(-((gy - cy) / 1200.0) ** 2) * (0.6 + 0.4 * np.cos((gx - cx) / 2500.0))
    hill = 150.0 * np.exp(-(((gx - cx + 2000.0) / 800.0) ** 2 + ((gy - SOUTH - 0.35 * SIZE * CELL) / 800.0) ** 2))
    return (200.0 + ridge + hill).astype(np.float32)


def ridge_dem(path, hole_under_observer=False, crs=EPSG):
    """Write the DEM at `path` (GeoTIFF) and return its Path.

    With `hole_under_observer`, a 10 x 10 cell block of nodata (-9999) covers the observer.
    `crs` None writes no CRS at all (no SetProjection).
    """
    z = heights()
    nodata = None
    if hole_under_observer:
        col = int((OBSERVER[0] - WEST) / CELL)
        row = int((NORTH - OBSERVER[1]) / CELL)
        z[row - 5:row + 5, col - 5:col + 5] = NODATA
        nodata = NODATA
    if crs is None:
        return _write_without_crs(path, z)
    return write_geotiff(path, z, GEOTRANSFORM, crs, nodata=nodata)


def _write_without_crs(path, z):
    from pathlib import Path

    from osgeo import gdal

    dataset = gdal.GetDriverByName("GTiff").Create(str(path), z.shape[1], z.shape[0], 1, gdal.GDT_Float32)
    dataset.SetGeoTransform(GEOTRANSFORM)
    dataset.GetRasterBand(1).WriteArray(z)
    dataset.FlushCache()
    dataset = None
    return Path(path)


def lonlat(point):
    """(lon, lat) of a UTM 35N point."""
    return _TO_LONLAT.transform(*point)


def point_arg(x, y, epsg):
    """A point as QGIS parses it: 'x,y [EPSG:n]' (9 decimals: 0.1 mm in degrees, 1 nm in metres)."""
    return f"{x:.9f},{y:.9f} [EPSG:{epsg}]"


def lonlat_arg(point):
    """A UTM 35N point given in EPSG:4326, as 'lon,lat [EPSG:4326]'."""
    return point_arg(*lonlat(point), 4326)
