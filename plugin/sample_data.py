"""A real DEM to try the plugin on: matplotlib's SRTM3 sample of the Jacksboro fault.

Debian's ``python3-matplotlib`` ships ``jacksboro_fault_dem.npz``, a 403 x 344 grid
of SRTM3 (3 arc-second, about 75 m x 93 m) heights in metres around Jellico,
on the Kentucky-Tennessee border: the south-west end of Pine Mountain, the
straight valley of the Jacksboro fault and the mountain front south-west of it.
This module turns it into a GeoTIFF in EPSG:4326 and names an observer and a
target that make a good first view. It uses GDAL and numpy only, never qgis.
"""
import os
import uuid

import numpy as np
from osgeo import gdal, osr

NPZ_NAME = "jacksboro_fault_dem.npz"
NPZ_PATH = "/usr/share/matplotlib/mpl-data/sample_data/" + NPZ_NAME
NODATA = -32768

# Observer: the broad valley floor at the foot of the mountain front, about
# 330 m above sea level. Target: a crest of that front 6.1 km away at azimuth
# 240 degrees, about 940 m. High ground seen from the observer spans azimuths of
# about 205 to 275 degrees, so a camera aimed at the target frames the whole face.
# Both points lie more than 10 km from every edge of the DEM.
OBSERVER_LONLAT = (-84.2000, 36.6050)
TARGET_LONLAT = (-84.2590, 36.5775)

# The view of `make demo`: from a summit of 865 m in the south-west of the DEM,
# an eye 7.5 m up (the paper's 5-10 m, so that the first 100 m do not fill the
# picture) looks north-east along the ridges of the fault zone: a green hill in
# front, then ridge behind ridge out to 15 km, through all 16 distance classes
# and the shades of the palette.
DEMO_OBSERVER_LONLAT = (-84.3675, 36.5158)
DEMO_AZIMUTH = 45.0
DEMO_OBSERVER_HEIGHT = 7.5
DEMO_FOCAL_LENGTH = 34.0


def jacksboro_npz_path():
    """Return the path of matplotlib's ``jacksboro_fault_dem.npz``.

    Looks in Debian's ``python3-matplotlib`` location first, then asks
    ``matplotlib.cbook.get_sample_data``. Raises ``FileNotFoundError`` when neither
    has it.
    """
    if os.path.isfile(NPZ_PATH):
        return NPZ_PATH
    try:
        from matplotlib import cbook

        path = str(cbook.get_sample_data(NPZ_NAME, asfileobj=False))
    except (ImportError, OSError, ValueError):
        path = None
    if path and os.path.isfile(path):
        return path
    raise FileNotFoundError(
        f"matplotlib's sample DEM {NPZ_NAME} was not found at {NPZ_PATH} nor by "
        "matplotlib.cbook.get_sample_data; install python3-matplotlib "
        "(apt-get install python3-matplotlib)"
    )


def _grid(npz_path):
    """Read the heights and the GDAL geotransform from the sample ``.npz``."""
    with np.load(npz_path) as data:
        elevation = np.ascontiguousarray(data["elevation"], dtype=np.int16)
        dx, dy = float(data["dx"]), float(data["dy"])
        xmin, xmax = float(data["xmin"]), float(data["xmax"])
        # The file's "ymin" is the larger latitude (36.7329167) and "ymax" the
        # smaller (36.44625), so take the north edge as the maximum of the two.
        north = max(float(data["ymin"]), float(data["ymax"]))
        south = min(float(data["ymin"]), float(data["ymax"]))
    rows, cols = elevation.shape
    # (xmax - xmin) / dx = 403 = cols and (north - south) / dy = 344 = rows
    # exactly, so the bounds are outer pixel edges, not sample centres: the
    # sample centres then fall on whole multiples of 3 arc-seconds, as SRTM3's
    # do. Row 0 is the north edge, hence the geotransform
    # (xmin, dx, 0, north, 0, -dy) = (-84.41375, 1/1200, 0, 36.7329167, 0, -1/1200).
    if round((xmax - xmin) / dx) != cols or round((north - south) / dy) != rows:
        raise ValueError(f"{npz_path}: bounds do not match a {cols} x {rows} grid")
    return elevation, (xmin, dx, 0.0, north, 0.0, -dy)


def jacksboro_geotiff(path):
    """Write the Jacksboro SRTM3 sample as a GeoTIFF at ``path`` and return ``path`` as str.

    The file is EPSG:4326, one int16 band of heights in metres, nodata -32768,
    tiled and DEFLATE-compressed. It is written to a temporary file in the same
    folder and then moved into place, so ``path`` never holds a partial file.
    Missing parent folders are created. Raises ``FileNotFoundError`` when
    python3-matplotlib's sample is missing, ``RuntimeError`` when GDAL fails.
    """
    path = os.fspath(path)
    elevation, geotransform = _grid(jacksboro_npz_path())
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{uuid.uuid4().hex}.tmp.tif")
    try:
        _write_int16_geotiff(tmp, elevation, geotransform)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _write_int16_geotiff(path, elevation, geotransform):
    """Write one int16 band in EPSG:4326 with GDAL, checking every step."""
    rows, cols = elevation.shape
    driver = gdal.GetDriverByName("GTiff")
    options = ["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=2"]
    dataset = driver.Create(path, cols, rows, 1, gdal.GDT_Int16, options)
    if dataset is None:
        raise RuntimeError(f"GDAL cannot create {path}: {gdal.GetLastErrorMsg()}")
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(4326)
    dataset.SetGeoTransform(geotransform)
    dataset.SetProjection(srs.ExportToWkt())
    dataset.SetMetadataItem("AREA_OR_POINT", "Area")
    band = dataset.GetRasterBand(1)
    band.SetNoDataValue(NODATA)
    band.SetUnitType("m")
    band.SetDescription("SRTM3 elevation")
    if band.WriteArray(elevation) != 0:
        raise RuntimeError(f"GDAL cannot write {path}: {gdal.GetLastErrorMsg()}")
    band.FlushCache()
    dataset.FlushCache()
    band = None
    dataset = None


def sample_observer():
    """Return ``(observer, target)``, each a ``(lon, lat)`` in EPSG:4326, for the Jacksboro DEM.

    The observer stands on the valley floor north-east of the mountain front and
    looks south-west up at it; the target is a crest of that front 6.1 km away
    and about 610 m higher.
    """
    return OBSERVER_LONLAT, TARGET_LONLAT


def demo_view():
    """Return the parameters of ``make demo``'s view: observer ``(lon, lat)`` in
    EPSG:4326, azimuth (degrees), observer height (m) and focal length (mm)."""
    return DEMO_OBSERVER_LONLAT, DEMO_AZIMUTH, DEMO_OBSERVER_HEIGHT, DEMO_FOCAL_LENGTH
