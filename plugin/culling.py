"""Reading only the terrain a view can show: the far pieces of the levels of detail that a DEM's
maxima prove hidden behind the near skyline are not read.

A maxima file (build_maxima) holds the highest height of each block of MAXIMA_BLOCK x MAXIMA_BLOCK
DEM cells (NaN where the block holds nodata). A render given one reads its levels (levels.LevelRead)
in two steps (read_culled):

1. the units (LevelRead.units: pieces of whole source blocks) within `near` metres, which it renders
   to that reach alone, with its own sampling (the caller's `skyline`): each column c's skyline
   tangent T(c), the tangent of the elevation of its highest terrain within `near` as the view's own
   samples and crest search find it;
2. the other units, but those proven hidden.

The proof. A column's line of sight at a tangent below T(c) meets the terrain (or nodata) before
the skyline's point, within `near`; one at T(c) or above passes over any ground farther out whose
tangent stays below T(c), and the view, whose samples within `near` are the near step's, fills no row
for it. A unit not read is filled (fill_culled) with a height c no block's maximum is under. That
changes the surface only in the cells touching it, and the hillshade at their nodes: within two nodes
of the unit. (The core renders the filled surface exactly, its shortcuts bounded by that surface's
own max levels; so what the view shows is what of the filled surface can show, which the proof makes
the true surface's.) So the unit may stay unread when every point within 8 nodes of it (R, the unit grown by
8 nodes) lies beyond `near`, and every block of the level's pooled maxima that R meets is hidden: for
every column c whose azimuth crosses the block X,

    max over d in [d_near(X), d_far(X)] of  (H(X) - eye) / d - drop d  <  T(c) - half a pixel,

with H(X) the highest maximum of X and the 8 blocks round it (a point's height, true or filled, is
at most the highest node within a node of it, a node's at most the highest DEM cell under it and
its resampling taps: all within X's neighbours, the pooled blocks being 8 nodes or more), and drop
the curvature's (1 - k) / 2R (camera.hpp's earth_drop). The left side is the highest the block's
ground can be seen at: (a / d - drop d) falls with d where a > 0, and peaks at d = sqrt(-a / drop)
otherwise. Half a pixel of tangent (0.5 p / f, at least half a row on either film) covers the
rounding of the two renders.

Its premises, checked: a level above level 0 must lie under the maxima (cubic overviews may rise above
them, overviews older than the DEM, or maxima older than the DEM where its cells are read): one whose
nodes read rise above them is read whole (_under_maxima); level 0, the DEM's cells, open_maxima checks in
a few blocks. With nodata in view the gap rule (api.GAPS_RULE) counts nodata as the
highest known height: unless the nodata read can hide from no column any height up to the highest the
units left unread hold (_nodata_unseen), the units whose maxima rise above the highest height read
are read too (settle), so that the gap rule's height is the one a full read gives. The relief rule's
measure (levels.plan_reliefs) is the one premise the maxima cannot keep: the caller reads the levels
again whole where the relief of the cells read calls for a lower lod_pixels.

GDAL and numpy; no qgis.
"""
from __future__ import annotations

import math
import os
import threading
from dataclasses import dataclass, field

import numpy as np
from osgeo import gdal

from . import levels, raster_io

MAXIMA_BLOCK = 32          # DEM cells a side of a maxima block
POOLED_NODES = 8           # a level's pooled maxima blocks span this many of its nodes at least
GROWN_NODES = 8            # nodes a unit is grown by for its proof (R)
# The longest step the proof allows, in nodes of the level stepped on: a point a pixel shows lies GROWN_NODES
# or more from a unit left unread; the sample before it, a step back, and the crest search between them
# read the nodes within a node of that step, and filling the unit changes the nodes within 2 of it.
MAX_STEP_NODES = GROWN_NODES - 4
NEAR_SHARE = 0.125         # the near step reads to this share of the reach ...
NEAR_LEAST = 1500.0        # ... and this many metres at least
MARGIN_PIXELS = 0.5        # of tangent, below each column's near skyline
SPOT_BLOCKS = 6            # blocks on each diagonal of a maxima file computed again from the DEM (open_maxima)
KEY = "PERSPECTIVE_MAXIMA"  # metadata key prefix of a maxima file


class Cancelled(RuntimeError):
    """build_maxima was stopped by its progress callback."""


class MaximaError(ValueError):
    """A maxima file that does not belong to the DEM (the message names the fix)."""


@dataclass(frozen=True)
class Maxima:
    """A maxima file of a DEM, once checked (open_maxima): its path, its block (cells a side) and the
    DEM's band it holds the maxima of."""

    path: str
    block: int
    band: int


@dataclass
class Culled:
    """What read_culled left unread: each unit, (level index, top, end, left, right), with its highest
    maximum (`tops`); the height they are filled with (fill_culled) and the near reach."""

    tops: dict = field(default_factory=dict, repr=False)  # each unit's highest maximum, by (level index,) + unit
    fill: float = math.nan
    near: float = 0.0
    reason: str = ""  # why nothing was left unread, when nothing was
    settle: bool = False  # nodata read may hide terrain from a column: settle() reads the units above the top
    overshoot: list = field(default_factory=list)  # levels whose overview rose above the maxima: read whole

    @property
    def units(self) -> list:
        """The units left unread, (level index, top, end, left, right), in order."""
        return sorted(self.tops)

    @property
    def cells(self) -> int:
        """The level nodes they hold."""
        return sum((end - top) * (right - left) for _, top, end, left, right in self.tops)


def _block_maxima(values: np.ndarray, block: int) -> np.ndarray:
    """The highest value of each block x block block of `values` (the last row and column of blocks
    may be partial: their cells), NaN where the block holds NaN."""
    rows, cols = values.shape
    padded = np.full((-(-rows // block) * block, -(-cols // block) * block), -np.inf, dtype=np.float32)
    padded[:rows, :cols] = values
    return padded.reshape(padded.shape[0] // block, block, padded.shape[1] // block, block).max(axis=(1, 3))


class OutputFailure(RuntimeError):
    """The maxima file cannot be written (the message says why)."""


def build_maxima(dem: str, output: str, band: int = 1, block: int = MAXIMA_BLOCK, progress=None) -> str:
    """Write the maxima file of band `band` of `dem` to `output` (a GeoTIFF): the highest height of each
    block x block block of DEM cells (its scale and offset applied; the DEM's last row and column of
    blocks may be partial), NaN where a block holds nodata. Read a row of blocks at a time, into a file
    beside `output` that replaces it once complete. `progress(fraction)` returning False stops it
    (raising Cancelled), and nothing is written then, as on any failure (raster_io.RasterError for the
    DEM, OutputFailure for the file)."""
    if block < 8 or block & (block - 1):
        raise ValueError(f"the block must be a power of two of 8 or more, not {block}")
    dataset = raster_io.open_raster(dem)
    raster_band = dataset.GetRasterBand(band)
    nodata, gain, offset = levels._conversion(raster_band, 1.0)
    width, height = dataset.RasterXSize, dataset.RasterYSize
    cols, rows = -(-width // block), -(-height // block)
    g = dataset.GetGeoTransform()
    partial = os.path.join(os.path.dirname(os.path.abspath(output)), f".{os.path.basename(output)}.{os.getpid()}.part.tif")
    try:
        out = gdal.GetDriverByName("GTiff").Create(partial, cols, rows, 1, gdal.GDT_Float32,
                                                   ["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3", "BIGTIFF=IF_SAFER"])
    except RuntimeError as error:
        raise OutputFailure(f"{output} cannot be written: {error}") from None
    try:
        out.SetGeoTransform((g[0], g[1] * block, g[2] * block, g[3], g[4] * block, g[5] * block))
        out.SetProjection(dataset.GetProjection())
        out.SetMetadata(_stamp(dataset, band, block))
        target = out.GetRasterBand(1)
        target.SetNoDataValue(float("nan"))
        full = np.empty((block, width), dtype=np.float32)
        for row in range(rows):
            strip = full[:min(block, height - row * block)]
            try:
                raster_io.read_converted(raster_band, (0, row * block, width, strip.shape[0]), strip, nodata, gain,
                                         offset)
            except RuntimeError as error:
                raise raster_io.read_failure(dem, error) from None
            try:
                target.WriteArray(_block_maxima(strip, block), 0, row)
            except RuntimeError as error:
                raise OutputFailure(f"{output} cannot be written: {error}") from None
            if progress is not None and progress((row + 1) / rows) is False:
                raise Cancelled("building the DEM maxima was cancelled; nothing was written")
        out.FlushCache()
        out = target = None
        os.replace(partial, output)
    except BaseException:
        out = target = None
        if os.path.exists(partial):
            os.remove(partial)
        raise
    return output


def _stamp(dataset, band: int, block: int) -> dict:
    """The metadata that ties a maxima file to its DEM: the block, the band, the DEM's size and grid, and
    the files its heights are read from (_files_stamp)."""
    g = dataset.GetGeoTransform()
    return {f"{KEY}_BLOCK": str(block), f"{KEY}_BAND": str(band),
            f"{KEY}_DEM_SIZE": f"{dataset.RasterXSize} x {dataset.RasterYSize}",
            f"{KEY}_DEM_GEOTRANSFORM": " ".join(repr(float(v)) for v in g),
            f"{KEY}_DEM": os.path.basename(dataset.GetDescription()),
            f"{KEY}_DEM_FILES": _files_stamp(dataset.GetDescription())}


def _files_stamp(dem: str) -> str:
    """A digest of the files the DEM's heights are read from (raster_io.source_files): each one's real
    path, size and modification time; of a VRT, its path alone (GDAL writes statistics into a VRT that
    QGIS opens), and none of the .aux.xml and .ovr beside them (statistics, overviews), so that it
    changes where the heights may have: the DEM edited or replaced, or another DEM on its grid."""
    import hashlib

    parts = []
    for real in sorted(raster_io.source_files([dem])):
        lower = real.lower()
        if lower.endswith((".aux.xml", ".ovr")):
            continue
        try:
            status = os.stat(real)
        except OSError:
            parts.append(f"{real}|missing")
            continue
        parts.append(real if lower.endswith(".vrt") else f"{real}|{status.st_size}|{status.st_mtime_ns}")
    return hashlib.sha1("\n".join(parts).encode("utf-8")).hexdigest()


def open_maxima(path: str, dem: str, band: int) -> Maxima:
    """The maxima file `path` of band `band` of `dem`, once it is known to be one (built by build_maxima
    from a DEM of that size and grid, and the same heights in a few of its blocks); else MaximaError."""
    fix = "build it from this DEM with Perspective Relief's 'Build DEM maxima' (perspective:demmaxima)"
    try:
        maxima = raster_io.open_raster(path)
    except raster_io.RasterError as error:
        raise MaximaError(f"{str(error).rstrip('.')}; check the path, or {fix}") from None
    items = maxima.GetMetadata() or {}
    block = items.get(f"{KEY}_BLOCK", "")
    if not block:
        raise MaximaError(f"{path} is not a maxima file: it has no {KEY}_BLOCK in its metadata; {fix}")
    if not block.isdigit() or int(block) < 8 or int(block) & (int(block) - 1) or maxima.RasterCount != 1:
        raise MaximaError(f"{path} is not a maxima file: its {KEY}_BLOCK, {block}, is no power of two of 8 or "
                          f"more, or it has {maxima.RasterCount} bands; {fix}")
    block = int(block)
    dataset = raster_io.open_raster(dem)
    if items.get(f"{KEY}_BAND") != str(band):
        raise MaximaError(f"{path} holds the maxima of band {items.get(f'{KEY}_BAND')}, not of band {band}; {fix}")
    expected = _stamp(dataset, band, block)
    for key in (f"{KEY}_DEM_SIZE", f"{KEY}_DEM_GEOTRANSFORM"):
        if items.get(key) != expected[key]:
            raise MaximaError(f"{path} was built from a DEM of another size or grid ({key.lower()[len(KEY) + 1:]} "
                              f"{items.get(key)}, this DEM's {expected[key]}); {fix}")
    if (maxima.RasterXSize, maxima.RasterYSize) != (-(-dataset.RasterXSize // block), -(-dataset.RasterYSize // block)):
        raise MaximaError(f"{path} has {maxima.RasterXSize} x {maxima.RasterYSize} blocks, not this DEM's; {fix}")
    try:
        _spot_check(path, maxima, dataset, band, block, fix)
    except RuntimeError as error:
        raise MaximaError(f"{path} or the DEM cannot be read ({error}); {fix}") from None
    built = items.get(f"{KEY}_DEM_FILES")
    if built and built != expected[f"{KEY}_DEM_FILES"]:  # edited away from the blocks checked, or another DEM
        raise MaximaError(f"{path} was built from {items.get(f'{KEY}_DEM', 'a DEM')} as its files were then; this DEM's "
                          "files are not those (the DEM edited or replaced since, or another DEM on its grid, such as "
                          f"a proposed terrain), and maxima of other heights would hide terrain that shows; {fix}")
    return Maxima(path=path, block=block, band=band)


def _spot_check(path, maxima, dataset, band: int, block: int, fix: str) -> None:
    """Compute SPOT_BLOCKS blocks of the maxima again from the DEM (along its diagonals, partial blocks at
    its edges as they are); a maxima file built from other heights is refused (MaximaError)."""
    cols, rows = maxima.RasterXSize, maxima.RasterYSize
    raster_band = dataset.GetRasterBand(band)
    nodata, gain, offset = levels._conversion(raster_band, 1.0)
    stored = maxima.GetRasterBand(1)
    spots = {(min(cols - 1, int(t * cols)), min(rows - 1, int(u * rows)))
             for t in np.linspace(0.0, 1.0, SPOT_BLOCKS) for u in (t, 1.0 - t)}
    for bx, by in sorted(spots):
        w = min(block, dataset.RasterXSize - bx * block)
        h = min(block, dataset.RasterYSize - by * block)
        strip = np.empty((h, w), dtype=np.float32)
        raster_io.read_converted(raster_band, (bx * block, by * block, w, h), strip, nodata, gain, offset)
        want = _block_maxima(strip, block)[0, 0]
        have = stored.ReadAsArray(bx, by, 1, 1)[0, 0]
        if not (want == have or (math.isnan(want) and math.isnan(have))):
            raise MaximaError(f"{path} does not hold this DEM's maxima (its block at column {bx}, row {by}: {have:g}, "
                              f"the DEM's {want:g}): it was built from another DEM on the same grid, or the DEM has "
                              f"changed since; {fix}")


def _pooled_size(block: int, level: int) -> int:
    """Cells a side of level `level`'s pooled maxima blocks: the file's block times a power of two,
    POOLED_NODES of the level's nodes at least."""
    size = block
    while size < POOLED_NODES << level:
        size *= 2
    return size


@dataclass
class _Pooled:
    """A level's pooled maxima over the view: M (metres, NaN unknown), each block's nearest and
    farthest map distance and the angles off the axis it spans, from block (bx0, by0) of `size` cells."""

    size: int
    bx0: int
    by0: int
    top: np.ndarray
    near: np.ndarray
    far: np.ndarray
    low: np.ndarray
    high: np.ndarray


# A maxima file's blocks held between renders (path -> (the file's stamp, values)), the one last read,
# when it holds at most HELD_BLOCKS: a render reads its window from it, not from the file again.
HELD_BLOCKS = 1 << 24
_held: dict = {}
_held_lock = threading.Lock()


def _read_base(maxima: Maxima, bx0: int, by0: int, nbx: int, nby: int, factor: float) -> np.ndarray:
    """Blocks [bx0, bx0 + nbx) x [by0, by0 + nby) of the maxima file, in metres (`factor`), NaN off it;
    MaximaError when the file cannot be read (gone, or changed into something else, since it was checked)."""
    out = np.full((nby, nbx), np.nan, dtype=np.float32)
    try:
        stat = os.stat(maxima.path)
        stamp = (stat.st_size, stat.st_mtime_ns, stat.st_ctime_ns, stat.st_ino, stat.st_dev)
        with _held_lock:
            held = _held.get(maxima.path)
            if held is not None and held[0] != stamp:
                held = None
        dataset = raster_io.open_raster(maxima.path)
        width, height = dataset.RasterXSize, dataset.RasterYSize
        if held is None and width * height <= HELD_BLOCKS:
            held = (stamp, dataset.GetRasterBand(1).ReadAsArray().astype(np.float32))
            with _held_lock:
                _held.clear()
                _held[maxima.path] = held
        x0, y0 = max(0, bx0), max(0, by0)
        x1, y1 = min(width, bx0 + nbx), min(height, by0 + nby)
        if x1 > x0 and y1 > y0:
            values = (held[1][y0:y1, x0:x1] if held is not None else
                      dataset.GetRasterBand(1).ReadAsArray(x0, y0, x1 - x0, y1 - y0).astype(np.float32))
            out[y0 - by0:y1 - by0, x0 - bx0:x1 - bx0] = values * np.float32(factor)
    except (OSError, RuntimeError, raster_io.RasterError) as error:
        raise MaximaError(f"{maxima.path} cannot be read ({error}); give the maxima file of this DEM, or leave it "
                          "empty") from None
    return out


def _centre_frame(info, frame, xs: np.ndarray, ys: np.ndarray, stride: int):
    """Frame (x, y) of the DEM pixel positions xs (columns) by ys (rows): exact at every `stride`-th,
    linear between along each axis."""
    sub_x = np.unique(np.append(xs[::stride], xs[-1]))
    sub_y = np.unique(np.append(ys[::stride], ys[-1]))
    px, py = np.meshgrid(sub_x.astype(float), sub_y.astype(float))
    g = info.geotransform
    fx, fy = frame.to_frame(g[0] + px * g[1] + py * g[2], g[3] + px * g[4] + py * g[5])

    def spread(values):
        values = np.asarray(values, dtype=float)
        if stride == 1:
            return values
        along = np.stack([np.interp(xs, sub_x, row) for row in values])  # (len(sub_y), len(xs))
        return np.stack([np.interp(ys, sub_y, along[:, j]) for j in range(len(xs))], axis=1)

    return spread(fx), spread(fy)


# The pooled blocks' centres are transformed exactly this far apart at most (metres), and linearly
# between: the frame's curvature over 2 km errs by under 0.1 m (0.6 m over 7 km, measured on SRTM1's
# grid at 35 degrees north), which the slack covers.
EXACT_EVERY = 2000.0
SLACK = 1.0  # metres added to each block's radius


def _pooled(maxima: Maxima, info, frame, level, axis: float, size: int, base: tuple) -> _Pooled:
    """Blocks of `size` cells over level `level`'s window grown by its units' growth and a block: their
    maxima (the file's blocks pooled, NaN where any is) and geometry (_Pooled), each block taken as the
    circle round it: half the diagonal of the widest steps between neighbouring centres, 1 % more, and
    SLACK."""
    w, grow = level.window, (GROWN_NODES << level.level) + size
    bx0, by0 = (w.xoff - grow) // size, (w.yoff - grow) // size
    bx1, by1 = -(-(w.xoff + w.xsize + grow) // size), -(-(w.yoff + w.ysize + grow) // size)
    nbx, nby = bx1 - bx0, by1 - by0
    f = size // maxima.block
    values, (fbx0, fby0) = base
    # The file's blocks of these pooled blocks, from the base read (which covers the coarsest).
    ox, oy = bx0 * f - fbx0, by0 * f - fby0
    part = values[oy:oy + nby * f, ox:ox + nbx * f]
    top = part.reshape(nby, f, nbx, f).max(axis=(1, 3)) if f > 1 else part.copy()
    xs, ys = (np.arange(nbx) + bx0 + 0.5) * size, (np.arange(nby) + by0 + 0.5) * size
    px, py = _centre_frame(info, frame, xs[:2], ys[:2], 1)  # the metres between neighbouring centres
    across = max(math.hypot(px[0, 1] - px[0, 0], py[0, 1] - py[0, 0]),
                 math.hypot(px[1, 0] - px[0, 0], py[1, 0] - py[0, 0]))
    stride = int(max(1, min(8, EXACT_EVERY // max(across, 1e-9))))
    cx, cy = _centre_frame(info, frame, xs, ys, stride)
    # The window is grown by a block or more each way: three blocks a side at least.
    step_x = np.hypot(np.diff(cx, axis=1), np.diff(cy, axis=1)).max()
    step_y = np.hypot(np.diff(cx, axis=0), np.diff(cy, axis=0)).max()
    radius = 0.5 * math.hypot(step_x, step_y) * 1.01 + SLACK
    centre = np.hypot(cx, cy)
    near = np.maximum(0.0, centre - radius)
    far = centre + radius
    angle = np.angle(np.exp(1j * (np.arctan2(cx, cy) - axis)))
    with np.errstate(invalid="ignore", divide="ignore"):
        spread = np.where(centre > 2.0 * radius, np.arcsin(np.minimum(1.0, radius / centre)), 4.0 * math.pi)
    return _Pooled(size, bx0, by0, top, near, far, angle - spread, angle + spread)


def _range_minimum(values: np.ndarray):
    """A function (i0, i1) -> min of values[i0:i1] elementwise (+inf where empty), by a sparse table."""
    table = [values]
    while (1 << len(table)) <= len(values):
        last, step = table[-1], 1 << (len(table) - 1)
        table.append(np.minimum(last[:-step], last[step:]))

    def query(i0, i1):
        length = i1 - i0
        out = np.full(i0.shape, np.inf)
        some = length > 0
        k = np.zeros(i0.shape, dtype=np.int64)
        k[some] = np.floor(np.log2(length[some])).astype(np.int64)
        for j in np.unique(k[some]):
            pick = some & (k == j)
            row = table[j]
            out[pick] = np.minimum(row[i0[pick]], row[i1[pick] - (1 << j)])
        return out

    return query


def _seen(height, near, far, eye: float, drop: float):
    """The highest tangent ground of `height` (metres) between map distances `near` and `far` can be
    seen at from the eye (the module's proof's left side), elementwise; inf for ground above the eye
    whose `near` is 0 (round the eye)."""
    a = np.asarray(height, dtype=float) - eye
    with np.errstate(invalid="ignore", divide="ignore"):
        if drop > 0.0:
            best = np.where(a > 0, near, np.clip(np.sqrt(np.maximum(-a, 0.0) / drop), near, far))
        else:
            best = np.where(a > 0, near, far)
        return np.where(best > 0, a / best - drop * best, np.inf)


def _least_floor(pooled: _Pooled, angles: np.ndarray, floor) -> np.ndarray:
    """The lowest `floor` (each column's near skyline tangent less the margin) over the columns each
    pooled block spans (`angles` the columns' angles off the axis, increasing); inf where none."""
    query = _range_minimum(np.asarray(floor, dtype=float))
    least = np.full(pooled.top.shape, np.inf)
    for shift in (-2.0 * math.pi, 0.0, 2.0 * math.pi):
        i0 = np.searchsorted(angles, (pooled.low + shift).ravel(), side="left")
        i1 = np.searchsorted(angles, (pooled.high + shift).ravel(), side="right")
        least = np.minimum(least, query(i0, i1).reshape(pooled.top.shape))
    return least


def _hidden(pooled: _Pooled, least: np.ndarray, eye: float, drop: float) -> np.ndarray:
    """Which pooled blocks are hidden (the module's proof): `least` the lowest near skyline floor over
    each block's columns (_least_floor), `eye` the eye's height, `drop` the curvature's factor."""
    m = pooled.top
    padded = np.pad(m, 1, constant_values=np.nan)
    rows, cols = m.shape
    grown = np.max([padded[i:i + rows, j:j + cols] for i in range(3) for j in range(3)], axis=0)  # NaN spreads
    with np.errstate(invalid="ignore"):
        return np.isfinite(grown) & (_seen(grown, pooled.near, pooled.far, eye, drop) < least)


def _unit_blocks(reading, index: int, pooled: _Pooled) -> list:
    """(unit, (y0, y1, x0, x1)) of each unit of level `index`: the pooled blocks its R (the unit grown by
    GROWN_NODES nodes) meets."""
    level = reading.plan.levels[index]
    size, w = 1 << level.level, level.window
    grow = GROWN_NODES * size
    rows, cols = pooled.top.shape
    out = []
    for unit in reading.units(index):
        top, end, left, right = unit
        x0 = max(0, (w.xoff + left * size - grow) // pooled.size - pooled.bx0)
        x1 = min(cols, (w.xoff + right * size + grow - 1) // pooled.size - pooled.bx0 + 1)
        y0 = max(0, (w.yoff + top * size - grow) // pooled.size - pooled.by0)
        y1 = min(rows, (w.yoff + end * size + grow - 1) // pooled.size - pooled.by0 + 1)
        out.append((unit, (y0, y1, x0, x1)))
    return out


def _under_maxima(grid: np.ndarray, level, pooled: _Pooled) -> bool:
    """Whether every node read of a level's `grid` lies at or under the highest maximum of its pooled
    block and those round it (within float32 rounding of the overview's means); a strip of blocks' rows
    at a time, nodata and the nodes not read (-inf) left out."""
    k = level.level
    per = pooled.size >> k  # nodes a pooled block spans
    rows, cols = pooled.top.shape
    ox, oy = (level.window.xoff - pooled.bx0 * pooled.size) >> k, (level.window.yoff - pooled.by0 * pooled.size) >> k
    round_top = np.pad(pooled.top, 1, constant_values=np.nan)
    grown = np.max([round_top[i:i + rows, j:j + cols] for i in range(3) for j in range(3)], axis=0)  # NaN spreads
    bound = grown + 1e-6 * np.maximum(1.0, np.abs(grown))
    h, w = grid.shape
    first = ox // per
    starts = np.arange(first, -(-(ox + w) // per)) * per - ox  # each block's first column in the grid
    starts = np.maximum(starts, 0)
    for by in range(oy // per, -(-(oy + h) // per)):
        strip = grid[max(0, by * per - oy):min(h, (by + 1) * per - oy)]
        highest = np.fmax.reduceat(np.fmax.reduce(strip, axis=0), starts)  # NaN is no height
        limit = bound[by, first:first + len(starts)]
        with np.errstate(invalid="ignore"):
            if np.any((highest > limit) & np.isfinite(limit)):
                return False
    return True


def _unit_top(level, unit: tuple, pooled: _Pooled) -> float:
    """The highest maximum of the pooled blocks the unit meets and of those round them: at least any of
    its nodes (a node's resampling taps reach a node past its block)."""
    size, w = 1 << level.level, level.window
    top, end, left, right = unit
    x0 = max(0, (w.xoff + left * size) // pooled.size - pooled.bx0 - 1)
    x1 = (w.xoff + right * size - 1) // pooled.size - pooled.bx0 + 2
    y0 = max(0, (w.yoff + top * size) // pooled.size - pooled.by0 - 1)
    y1 = (w.yoff + end * size - 1) // pooled.size - pooled.by0 + 2
    return float(pooled.top[y0:y1, x0:x1].max())


def _proven(blocks: list, hidden: np.ndarray) -> list:
    """Whether every pooled block each unit's R meets (_unit_blocks) is hidden."""
    blocked = np.pad((~hidden).astype(np.int64), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    return [blocked[y1, x1] - blocked[y0, x1] - blocked[y1, x0] + blocked[y0, x0] == 0
            for _, (y0, y1, x0, x1) in blocks]


def near_reach(reach: float) -> float:
    """The reach of the near step (read_culled)."""
    return max(NEAR_LEAST, NEAR_SHARE * reach)


def read_culled(reading, maxima: Maxima, info, frame, axis: float, angles: np.ndarray, pixel_angle: float,
                factor: float, drop: float, reach: float, longest: float, skyline, step_nodes: float = 0.5) -> Culled:
    """Read the levels of `reading` (levels.LevelRead) but the units the maxima prove hidden (the module's
    proof), leaving those -inf; what was left unread (Culled). `angles` are the columns' angles off the
    axis `axis` (radians), `pixel_angle` a pixel's (its side over the focal length), `factor` metres a
    unit of the DEM's heights, `drop` the curvature's factor, `longest` the core's longest step at level 0
    (metres; 2^k times it at level k), `step_nodes` its longest step in nodes of a level (max_step_cells,
    at most MAX_STEP_NODES for the proof to hold); `skyline(grids, origins, near)` renders the
    levels' grids (each from node `origins[k]` of its full level) to reach `near` and gives (each column's
    skyline tangent, NaN where none shows; the eye's height)."""
    plan = reading.plan
    near = near_reach(reach)
    if near >= reach:
        reading.read()
        return Culled(near=near, reason=f"the reach is within the near step's {near:.0f} m")
    if step_nodes > MAX_STEP_NODES:
        reading.read()
        return Culled(near=near, reason=f"the sampling's steps reach {step_nodes:g} cells (max_step_cells, "
                                        f"SAMPLING_MAX_STEP), longer than the {MAX_STEP_NODES} that the proof allows")
    sizes = {index: _pooled_size(maxima.block, level.level) for index, level in enumerate(plan.levels)
             if not level.off_dem}
    base, base_origin = _base_over(maxima, plan, max(sizes.values()), factor)
    pooled = {index: _pooled(maxima, info, frame, plan.levels[index], axis, size, (base, base_origin))
              for index, size in sizes.items()}
    blocks = {index: _unit_blocks(reading, index, p) for index, p in pooled.items()}
    first = [[unit for unit, (y0, y1, x0, x1) in blocks.get(index, ())
              if pooled[index].near[y0:y1, x0:x1].min() < near] for index in range(len(plan.levels))]
    reading.read(first)
    tangents, eye = skyline(*_near_grids(reading, first), near)
    floor = np.where(np.isfinite(tangents), tangents, -np.inf) - MARGIN_PIXELS * pixel_angle
    culled = Culled(near=near)
    leasts = {index: _least_floor(p, angles, floor) for index, p in pooled.items()}
    rest, tops, read_blocks = _prove(reading, pooled, blocks, first, leasts, eye, drop)
    _set_units(reading.grids, tops, -np.inf)  # as the pieces not read (a level read whole holds no -inf yet)
    reading.read(rest)
    tops = _read_above_maxima(reading, pooled, tops, culled)
    finite = base[np.isfinite(base)]
    culled.fill = float(finite.min()) if finite.size else -1.0e4
    nodata = any(np.isnan(pooled[index].top[read_blocks[index]]).any() for index in read_blocks)
    if nodata and tops:  # the gap rule's height, the highest known, may be one the units left unread hold
        # Above every height read (the maxima of the blocks the units read meet) and every unit left unread.
        height = max([max(tops.values())] + [float(np.nanmax(np.where(read_blocks[i], pooled[i].top, np.nan)))
                                              for i in read_blocks if np.isfinite(pooled[i].top[read_blocks[i]]).any()])
        culled.settle = not _nodata_unseen(pooled, read_blocks, leasts, height, eye, drop, longest, plan)
    culled.tops = tops
    return culled


def _prove(reading, pooled: dict, blocks: dict, first: list, leasts: dict, eye: float, drop: float) -> tuple:
    """(units to read, per level; {(level index,) + unit: its highest maximum (_unit_top)} of the units
    proven hidden; per level, the pooled blocks the units read meet): each unit beyond the near step
    (not in `first`) whose R meets hidden blocks alone (_hidden, _proven) is proven hidden."""
    plan = reading.plan
    rest, tops, read_blocks = [[] for _ in plan.levels], {}, {}
    for index, p in pooled.items():
        close = set(first[index])
        hidden = _hidden(p, leasts[index], eye, drop)
        read_blocks[index] = np.zeros(p.top.shape, dtype=bool)
        for (unit, (y0, y1, x0, x1)), proven in zip(blocks[index], _proven(blocks[index], hidden)):
            if unit not in close and proven:
                tops[(index,) + unit] = _unit_top(plan.levels[index], unit, p)
                continue
            if unit not in close:
                rest[index].append(unit)
            read_blocks[index][y0:y1, x0:x1] = True
    return rest, tops, read_blocks


def _read_above_maxima(reading, pooled: dict, tops: dict, culled: Culled) -> dict:
    """`tops` but the units of the levels (above level 0) whose heights read rise above the maxima
    (_under_maxima: cubic overviews may, overviews older than the DEM, or maxima older than it), which
    are read: the proof would not hold there. Those levels are noted in culled.overshoot."""
    plan = reading.plan
    again = [[] for _ in plan.levels]
    for index in sorted({key[0] for key in tops}):
        # Level 0 is the DEM's cells, which the maxima are of (open_maxima checked blocks of them); each
        # level above is their means, or an overview.
        if plan.levels[index].level > 0 and not _under_maxima(reading.grids[index], plan.levels[index], pooled[index]):
            again[index] = [key[1:] for key in tops if key[0] == index]
            culled.overshoot.append(plan.levels[index].level)
    if any(again):
        reading.read(again)
        tops = {key: top for key, top in tops.items() if not again[key[0]]}
    return tops


def settle(reading, culled: Culled) -> float:
    """The gap rule's height (levels.plan_top) of the finished grids of a culled read: where nodata read
    could hide terrain from some column (culled.settle), first the units left unread whose maxima lie
    above it are read (their pieces need no finishing: no nodata borders them, no DEM edge is near), so
    that it is the height a full read gives: no unit still unread holds a higher node."""
    plan = reading.plan
    top = levels.plan_top(plan, reading.grids)
    if culled.settle:
        again = [[] for _ in plan.levels]
        for key, unit_top in culled.tops.items():
            if not unit_top <= top:
                again[key[0]].append(key[1:])
        if any(again):
            reading.read(again)
            culled.tops = {key: unit_top for key, unit_top in culled.tops.items() if unit_top <= top}
            top = levels.plan_top(plan, reading.grids)
        culled.fill = min(culled.fill, top)
    return top


def _nodata_unseen(pooled: dict, read_blocks: dict, leasts: dict, height: float, eye: float, drop: float,
                   longest: float, plan) -> bool:
    """Whether nodata read could hide no height up to `height` from any column: every pooled block
    holding nodata that the units read meet is hidden (_seen) at that height, from its near distance
    less a level's longest step (the core's gap rule counts nodata from the step before). Then the gap
    rule flags no row whatever height up to `height` it takes for nodata: each column's gap row lies
    below its near skyline, as the terrain any shortcut skips does."""
    for index, p in pooled.items():
        where = read_blocks[index] & np.isnan(p.top)
        if not where.any():
            continue
        step = longest * (1 << plan.levels[index].level)
        near = np.maximum(0.0, p.near[where] - step)
        with np.errstate(invalid="ignore"):
            if not (_seen(height, near, p.far[where], eye, drop) < leasts[index][where]).all():
                return False
    return True


def _base_over(maxima: Maxima, plan, coarsest: int, factor: float) -> tuple:
    """(the maxima file's blocks in metres, the first one's (col, row)) over the plan's frame, grown by
    a coarsest pooled block and its levels' growth, in whole coarsest blocks."""
    w, f = plan.frame, coarsest // maxima.block
    grow = coarsest + (GROWN_NODES << max(level.level for level in plan.levels)) + coarsest
    cbx0, cby0 = (w.xoff - grow) // coarsest, (w.yoff - grow) // coarsest
    cbx1 = -(-(w.xoff + w.xsize + grow) // coarsest)
    cby1 = -(-(w.yoff + w.ysize + grow) // coarsest)
    origin = (cbx0 * f, cby0 * f)
    return _read_base(maxima, origin[0], origin[1], (cbx1 - cbx0) * f, (cby1 - cby0) * f, factor), origin


def _near_grids(reading, first: list) -> tuple:
    """(grids, origins) of the near step: each level's grid cut to the units read (`first`), its origin
    moved with it (a level none of whose units were read: one node of -inf at its origin)."""
    grids, origins = [], []
    for level, grid, units in zip(reading.plan.levels, reading.grids, first):
        if level.off_dem or not units:
            grids.append(np.full((1, 1), -np.inf, dtype=np.float32))
            origins.append(level.origin)
            continue
        top, end = min(u[0] for u in units), max(u[1] for u in units)
        left, right = min(u[2] for u in units), max(u[3] for u in units)
        grids.append(np.ascontiguousarray(grid[top:end, left:right]))
        origins.append((level.origin[0] + left, level.origin[1] + top))
    return grids, origins


def read_shown(reading, culled: Culled) -> None:
    """Read the levels of `reading` (a levels.LevelRead over the plan of the culled read, of another
    raster on the DEM's grid: its hillshade) but for its units wholly inside those `culled` left unread
    (units_shown), which hold -inf."""
    _set_units(reading.grids, culled.tops, -np.inf)  # as the pieces not read (a level read whole holds no -inf yet)
    reading.read(units_shown(reading, culled))


def units_shown(reading, culled: Culled) -> list:
    """Per level of `reading` (a levels.LevelRead over the plan of the culled read, of another raster on
    the DEM's grid: its hillshade), the units that do not lie wholly inside the units `culled` left
    unread, which LevelRead.read takes: what a pixel may show. A pixel takes the brightness of the point
    it shows and of the sample before it (the fill's ramp between them), read from the nodes within a
    node of them: all of them outside the nodes the proof made hidden (MAX_STEP_NODES)."""
    out = []
    for index, level in enumerate(reading.plan.levels):
        mine = [unit[1:] for unit in culled.tops if unit[0] == index]
        if not mine or level.off_dem:
            out.append(None)  # all of it
            continue
        unread = np.zeros(level.shape, dtype=bool)
        for top, end, left, right in mine:
            unread[top:end, left:right] = True
        out.append([unit for unit in reading.units(index)
                    if not unread[unit[0]:unit[1], unit[2]:unit[3]].all()])
    return out


def fill_culled(grids: list, culled: Culled) -> None:
    """Fill the units left unread (read_culled) with their height, in place."""
    _set_units(grids, culled.tops, culled.fill)


def _set_units(grids: list, units, value: float) -> None:
    """Set the nodes of `units` ((level index, top, end, left, right) each) of the levels' `grids` to `value`."""
    for index, top, end, left, right in units:
        grids[index][top:end, left:right] = value
