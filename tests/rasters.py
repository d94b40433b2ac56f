"""Small synthetic GeoTIFFs for tests, written with GDAL alone."""
import os
from pathlib import Path

import numpy as np
from osgeo import gdal, gdal_array, osr


def write_geotiff(path, array, geotransform, epsg_or_wkt, nodata=None, options=()):
    """Write ``array`` as a GeoTIFF at ``path`` and return the path as a ``Path``.

    ``array`` is 2-D (one band) or 3-D (bands, rows, columns). Its dtype is kept
    when GDAL has a matching type (int16, uint8, float32, float64, ...); bool
    becomes Byte and anything else float32. ``geotransform`` is GDAL's six-tuple.
    ``epsg_or_wkt`` is an EPSG code as an int, or any string that
    ``OSRSetFromUserInput`` accepts (WKT, ``"EPSG:32635"``, a PROJ string).
    ``nodata``, when given, is set on every band; ``options`` are GDAL creation
    options (``"TILED=YES"``, ...). Missing parent folders are
    created. Raises ``ValueError`` for a bad array or CRS, ``RuntimeError`` when
    GDAL fails.
    """
    path = Path(os.fspath(path))
    data = np.asarray(array)
    if data.ndim == 2:
        data = data[np.newaxis]
    if data.ndim != 3 or 0 in data.shape:
        raise ValueError(f"expected a non-empty 2-D or 3-D array, got shape {np.shape(array)}")
    if data.dtype == np.bool_:
        data = data.astype(np.uint8)
    gdal_type = gdal_array.NumericTypeCodeToGDALTypeCode(data.dtype)
    if gdal_type is None or data.dtype.kind == "c":
        data = data.astype(np.float32)
        gdal_type = gdal.GDT_Float32

    srs = osr.SpatialReference()
    if isinstance(epsg_or_wkt, (int, np.integer)):
        status = srs.ImportFromEPSG(int(epsg_or_wkt))
    else:
        status = srs.SetFromUserInput(str(epsg_or_wkt))
    if status != 0:
        raise ValueError(f"unknown CRS: {epsg_or_wkt!r}")

    path.parent.mkdir(parents=True, exist_ok=True)
    bands, rows, cols = data.shape
    dataset = gdal.GetDriverByName("GTiff").Create(str(path), cols, rows, bands, gdal_type, list(options))
    if dataset is None:
        raise RuntimeError(f"GDAL cannot create {path}: {gdal.GetLastErrorMsg()}")
    dataset.SetGeoTransform(tuple(float(v) for v in geotransform))
    dataset.SetProjection(srs.ExportToWkt())
    for index in range(bands):
        band = dataset.GetRasterBand(index + 1)
        if nodata is not None:
            band.SetNoDataValue(float(nodata))
        if band.WriteArray(data[index]) != 0:
            raise RuntimeError(f"GDAL cannot write {path}: {gdal.GetLastErrorMsg()}")
    dataset.FlushCache()
    dataset = None
    return path


def read_only_csv_types(folder, stem, key):
    """A read-only `<stem>.csvt` in `folder` holding '"String"', beside the CSV an output `key` is to write,
    and the refusal that output's checks give for it: (its Path, the message)."""
    types = Path(folder) / f"{stem}.csvt"
    types.write_text('"String"\n')
    types.chmod(0o444)
    return types, f"{key}: its column types {types} is read-only; make it writable (chmod u+w) or choose another file"


def sparse_dem(path, n, origin=(500000.0, 4400000.0), epsg=32635):
    """An n x n Float32 GeoTIFF of 1 m cells, its south-west corner at `origin` in EPSG:`epsg` (UTM 35N),
    every block 0 and none written: it takes no room on disk (SPARSE_OK). Its path."""
    dataset = gdal.GetDriverByName("GTiff").Create(str(path), n, n, 1, gdal.GDT_Float32, ["SPARSE_OK=TRUE", "TILED=YES"])
    dataset.SetGeoTransform((origin[0], 1.0, 0.0, origin[1] + n, 0.0, -1.0))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(epsg)
    dataset.SetProjection(srs.ExportToWkt())
    dataset = None
    return str(path)
