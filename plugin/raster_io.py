"""Raster input and output with GDAL: window reads, resampling onto a grid,
and GeoTIFF writes that never leave a partial file behind.

GDAL and numpy only; this module does not import qgis.
"""
from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
from osgeo import gdal, osr

gdal.UseExceptions()


class RasterError(Exception):
    """A raster could not be opened, read or written; the message says why."""


@dataclass(frozen=True)
class Window:
    """A block of pixels: offset and size, in pixels of the full raster."""

    xoff: int
    yoff: int
    xsize: int
    ysize: int


@dataclass(frozen=True)
class RasterInfo:
    """What the renderer needs to know of a raster before reading it."""

    path: str
    width: int
    height: int
    band_count: int
    geotransform: tuple
    crs_wkt: str
    nodata: float | None
    data_type: str


def _open(path: str) -> gdal.Dataset:
    try:
        dataset = gdal.Open(str(path), gdal.GA_ReadOnly)
    except RuntimeError as error:
        raise RasterError(f"GDAL cannot open {path}: {error}") from None
    if dataset is None:
        raise RasterError(f"GDAL cannot open {path}")
    return dataset


def describe(path: str, band: int = 1) -> RasterInfo:
    """Size, georeferencing and nodata of band `band` (1-based) of raster `path`."""
    dataset = _open(path)
    if not 1 <= band <= dataset.RasterCount:
        raise RasterError(f"{path} has {dataset.RasterCount} band(s); band {band} does not exist")
    raster_band = dataset.GetRasterBand(band)
    return RasterInfo(
        path=str(path),
        width=dataset.RasterXSize,
        height=dataset.RasterYSize,
        band_count=dataset.RasterCount,
        geotransform=tuple(dataset.GetGeoTransform(can_return_null=True) or ()),
        crs_wkt=dataset.GetProjection() or "",
        nodata=raster_band.GetNoDataValue(),
        data_type=gdal.GetDataTypeName(raster_band.DataType),
    )


def geo_to_pixel(geotransform, x, y):
    """GDAL pixel/line coordinates (pixel corners at whole numbers) of georeferenced points.

    Inverts x = g0 + P g1 + L g2, y = g3 + P g4 + L g5 (GDAL's geotransform).
    """
    g0, g1, g2, g3, g4, g5 = geotransform
    det = g1 * g5 - g2 * g4
    dx = np.asarray(x, dtype=float) - g0
    dy = np.asarray(y, dtype=float) - g3
    return (g5 * dx - g2 * dy) / det, (-g4 * dx + g1 * dy) / det


def pixel_to_geo(geotransform, pixel, line):
    """Georeferenced coordinates of GDAL pixel/line coordinates."""
    g0, g1, g2, g3, g4, g5 = geotransform
    pixel = np.asarray(pixel, dtype=float)
    line = np.asarray(line, dtype=float)
    return g0 + pixel * g1 + line * g2, g3 + pixel * g4 + line * g5


def _as_float(values: np.ndarray, nodata) -> np.ndarray:
    out = np.array(values, dtype=np.float32, order="C")
    if nodata is not None and not np.isnan(nodata):
        out[values == nodata] = np.nan
    out[~np.isfinite(out)] = np.nan
    return out


def read_window(path: str, band: int, window: Window) -> np.ndarray:
    """Band `band` of `path` inside `window`, as C-contiguous float32 with NaN for nodata."""
    dataset = _open(path)
    raster_band = dataset.GetRasterBand(band)
    try:
        values = raster_band.ReadAsArray(window.xoff, window.yoff, window.xsize, window.ysize)
    except RuntimeError as error:
        raise RasterError(f"GDAL cannot read {path}: {error}") from None
    if values is None:
        raise RasterError(f"GDAL cannot read {path}")
    return _as_float(values, raster_band.GetNoDataValue())


def read_on_grid(path: str, band: int, geotransform, width: int, height: int, crs_wkt: str,
                 source_crs_wkt: str | None = None) -> np.ndarray:
    """Band `band` of `path` resampled bilinearly onto a target grid, as float32 with NaN for nodata.

    The grid is `width` x `height` pixels of `geotransform` (any GDAL
    geotransform, rotated or south-up too) in CRS `crs_wkt`; `source_crs_wkt`
    overrides the CRS of `path` when given.
    """
    source = _open(path)
    if not 1 <= band <= source.RasterCount:
        raise RasterError(f"{path} has {source.RasterCount} band(s); band {band} does not exist")
    target = gdal.GetDriverByName("MEM").Create("", width, height, 1, gdal.GDT_Float32)
    target.SetGeoTransform(tuple(geotransform))
    target.SetProjection(crs_wkt)
    target.GetRasterBand(1).SetNoDataValue(float("nan"))
    target.GetRasterBand(1).Fill(float("nan"))
    options = gdal.WarpOptions(resampleAlg="bilinear", srcSRS=source_crs_wkt or None, dstNodata=float("nan"))
    try:
        one_band = gdal.Translate("", source, format="VRT", bandList=[band])
        gdal.Warp(target, one_band, options=options)
    except RuntimeError as error:
        raise RasterError(f"GDAL cannot resample {path}: {error}") from None
    return _as_float(target.GetRasterBand(1).ReadAsArray(), None)


def _siblings(path: str) -> list[str]:
    return [path + ".aux.xml"]


def write_geotiff(path: str, array: np.ndarray, *, geotransform=None, crs_wkt: str = "",
                  nodata: float | None = None, colors: np.ndarray | None = None,
                  metadata: dict | None = None, description: str = "", mask: np.ndarray | None = None,
                  unit: str = "") -> str:
    """Write a one-band GeoTIFF atomically: to a temporary file beside `path`, then renamed.

    `colors`, an (n, 3) or (n, 4) uint8 array, becomes the band's colour table.
    `metadata` strings land in the file's default metadata domain. `mask`,
    uint8 with 0 where pixels are unknown, becomes an internal mask band.
    `unit` is the band's unit (e.g. 'm'). An engineering (local) CRS, which
    GeoTIFF's keys hold only by name and unit size, is also written whole into
    the ``.aux.xml`` beside the file, where GDAL reads it first. A failure
    leaves any earlier file at `path` as it was.
    """
    path = os.path.abspath(str(path))
    folder = os.path.dirname(path)
    if not os.path.isdir(folder):
        raise RasterError(f"the folder of {path} does not exist")
    types = {np.dtype(np.uint8): gdal.GDT_Byte, np.dtype(np.float32): gdal.GDT_Float32,
             np.dtype(np.int16): gdal.GDT_Int16, np.dtype(np.float64): gdal.GDT_Float64}
    if array.dtype not in types:
        raise RasterError(f"cannot write dtype {array.dtype}")
    handle, temporary = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp.tif", dir=folder)
    os.close(handle)
    dataset = band = None
    failure = None
    try:
        driver = gdal.GetDriverByName("GTiff")
        # Fast DEFLATE on all cores: half the time of the default level for files 10 % larger.
        options = ["COMPRESS=DEFLATE", "ZLEVEL=1", "NUM_THREADS=ALL_CPUS", "TILED=YES"]
        if array.dtype == np.float32:
            options.append("PREDICTOR=3")
        dataset = driver.Create(temporary, array.shape[1], array.shape[0], 1, types[array.dtype], options)
        if geotransform:
            dataset.SetGeoTransform(tuple(geotransform))
        if crs_wkt:
            dataset.SetProjection(crs_wkt)
        if metadata:
            dataset.SetMetadata({str(k): str(v) for k, v in metadata.items()})
        band = dataset.GetRasterBand(1)
        if description:
            band.SetDescription(description)
        if unit:
            band.SetUnitType(unit)
        if nodata is not None:
            band.SetNoDataValue(float(nodata))
        if colors is not None:
            table = gdal.ColorTable()
            for index, color in enumerate(np.asarray(colors, dtype=np.uint8)):
                table.SetColorEntry(index, tuple(int(c) for c in color[:3]) + (int(color[3]) if len(color) > 3 else 255,))
            band.SetRasterColorTable(table)
            band.SetRasterColorInterpretation(gdal.GCI_PaletteIndex)
        band.WriteArray(array)
        if mask is not None:
            gdal.SetThreadLocalConfigOption("GDAL_TIFF_INTERNAL_MASK", "YES")
            try:
                dataset.CreateMaskBand(gdal.GMF_PER_DATASET)
            finally:
                gdal.SetThreadLocalConfigOption("GDAL_TIFF_INTERNAL_MASK", None)
            band.GetMaskBand().WriteArray(np.where(mask > 0, 255, 0).astype(np.uint8))
        band.FlushCache()
        dataset.FlushCache()
        dataset = None
        if crs_wkt and _is_local(crs_wkt):
            _write_pam_crs(temporary, crs_wkt)
        os.replace(temporary, path)
        for sibling in _siblings(temporary):
            if os.path.exists(sibling):
                os.replace(sibling, path + sibling[len(temporary):])
    except (RuntimeError, OSError) as error:
        failure = f"cannot write {path}: {error}"  # raised below, once the exception no longer holds the file
    finally:
        # A failure can leave the temporary file open: close it before removing it (GDAL may
        # report the failure once more as it closes; Windows would refuse to remove an open file).
        band = dataset = None
        for leftover in [temporary] + _siblings(temporary):
            if os.path.exists(leftover):
                os.remove(leftover)
    if failure:
        raise RasterError(failure)
    return path


def _is_local(crs_wkt: str) -> bool:
    srs = osr.SpatialReference()
    return srs.ImportFromWkt(crs_wkt) == 0 and bool(srs.IsLocal())


def _write_pam_crs(path: str, crs_wkt: str) -> None:
    """Put `crs_wkt` into the ``.aux.xml`` of the closed GeoTIFF `path` (a read-only
    dataset keeps a new CRS there, and GDAL reads it before the GeoTIFF keys)."""
    dataset = gdal.Open(path, gdal.GA_ReadOnly)
    dataset.SetProjection(crs_wkt)
    dataset = None


def write_text(path: str, text: str) -> str:
    """Write a small text file (a style sidecar) atomically."""
    path = os.path.abspath(str(path))
    handle, temporary = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", dir=os.path.dirname(path))
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as stream:
            stream.write(text)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)
    return path


def srs_wkt(definition) -> str:
    """WKT of a CRS given as anything osr understands (WKT, 'EPSG:n', PROJ string)."""
    srs = osr.SpatialReference()
    srs.SetFromUserInput(str(definition))
    return srs.ExportToWkt()
