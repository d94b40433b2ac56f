"""What the view sees, back on the map: the ground at each pixel, the skyline's
ground points, and the footprint of the cells seen.

Everything here is read off a render's own depth (its per-pixel map distance)
and the terrain it read (one DEM window, or levels of detail read apart), so the
map agrees with the picture:

- The pixel of column k at map distance d shows the ground at frame point
  (d sin a_k, d cos a_k), a_k the column's true azimuth: the frame is
  azimuthal equidistant about the observer, so a geodesic from the observer is
  a straight radial line in it and keeps its length (Snyder 1987, p. 191). The
  frame map carries that point onto the DEM (``_core.ground``), and the ground
  height is the DEM's bilinear height there, as the renderer reads it (from the
  level of detail it read at that distance: a level read apart, or a mean level
  the core built from the window).
- A DEM cell is seen when its centre is (the convention of ``r.viewshed`` and
  ``gdal_viewshed``). The centre is a node of the DEM, so it lies on the
  bilinear surface the renderer draws; it is seen when its elevation from the
  eye reaches that of the highest terrain in front of its cell, which the core
  records for each column as its march goes out. A centre at map distance d
  and height z is seen from the eye under tan(e) = (z - eye - drop(d)) / d and
  projects to continuous column c; M_k(x_k), the tangent of the highest
  terrain of column k nearer than x_k, where that column's line of sight enters
  the cell (d where it passes by), interpolated linearly in c between the two
  columns whose centres bracket it (as r.viewshed interpolates its horizon
  between neighbouring lines of sight), is the bound tan(e) must reach. The
  cell's own ground does not count, as the peers test a cell against the cells
  between it and the eye. The
  render tests every cell in its own call (``_core.render(footprint_lattice=)``,
  native/src/footprint.cpp), the cells' frame positions bilinear in a
  :class:`NodeLattice` of exact ones.

numpy and pyproj only (through :mod:`frames`); no qgis, no GDAL.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _core, frames, raster_io

# The footprint's values (uint8): 1..16, the distance class of a cell whose centre is seen;
FOOTPRINT_NODATA = 255  # outside the field of view or the reach (off the image, past the reach, or nodata)
FOOTPRINT_UNSEEN = 0    # inside them, but hidden, or behind a gap (what lies there is unknown)
HORIZON_FIELDS = ("column", "azimuth_deg", "elevation_deg", "distance_m", "x", "y", "z", "foreground_m", "truncated")
HORIZON_INTEGER_FIELDS = ("column", "truncated")


@dataclass(frozen=True)
class Scene:
    """What a render knew of the ground: its camera, frame, DEM window (or levels) and frame map."""

    camera: object            # api.Camera
    frame: object             # frames.ObserverFrame
    heights: object           # the DEM window read, float32, NaN for nodata; or the levels read apart, level 0 first
    window: raster_io.Window  # the window the frame map locates (of level 0, for levels)
    geotransform: tuple       # the DEM's GDAL geotransform
    map_col: np.ndarray
    map_row: np.ndarray
    map_origin: tuple
    map_step: float
    origins: object = None       # levels read apart: each one's first node within its full level (col, row)
    level_starts: object = None  # the distance (m) from which each level is read, as the render read them (for
                                 # one window, its mean levels the core built); None: Z from the window's cells

    def node_transform(self) -> tuple:
        """DEM node (col, row) of the window to the DEM's CRS (see :func:`node_transform`)."""
        return node_transform(self.geotransform, self.window)

    def window_geotransform(self) -> tuple:
        """GDAL geotransform of the window's cells."""
        return raster_io.window_geotransform(self.geotransform, self.window)

    def ground(self, distance: np.ndarray, azimuths) -> np.ndarray:
        """(3, rows, cols) X, Y, Z of the ground at `distance` (float32, rows x cols) along `azimuths` (degrees);
        with `level_starts`, Z from the level the render read at that distance."""
        return _core.ground(np.ascontiguousarray(distance, dtype=np.float32),
                            np.ascontiguousarray(azimuths, dtype=np.float64), self.heights, self.map_col,
                            self.map_row, self.map_origin, self.map_step, self.node_transform(),
                            origins=self.origins, level_starts=self.level_starts)


def node_transform(geotransform, window) -> tuple:
    """DEM node (col, row) of `window` to the DEM's CRS, from the DEM's GDAL `geotransform`: node
    (0, 0) is the centre of the window's first cell."""
    g0, g1, g2, g3, g4, g5 = geotransform
    c0, r0 = window.xoff + 0.5, window.yoff + 0.5
    return (g0 + c0 * g1 + r0 * g2, g1, g2, g3 + c0 * g4 + r0 * g5, g4, g5)


def ground_raster(scene: Scene, distance: np.ndarray) -> np.ndarray:
    """X, Y, Z (DEM CRS; Z the DEM's bilinear height) of the ground at each pixel centre, shape (3, H, W);
    NaN for sky and gaps."""
    return scene.ground(distance, scene.camera.column_azimuths())


def horizon_table(scene: Scene, skyline_distance, skyline_tangent, distance, skyline_end, skyline_row) -> dict:
    """The skyline of each column on the ground: arrays named as ``HORIZON_FIELDS``.

    ``elevation_deg`` is the skyline's elevation angle from the eye, located between samples as the
    core locates crests (apparent: curvature and refraction included, as rendered); ``distance_m``,
    ``x``, ``y``, ``z`` its ground point; ``foreground_m`` the distance of the nearest terrain the
    column shows. All NaN in a column where no terrain shows. ``truncated`` is 1 where the terrain at
    which the column's march ends (the reach, where nodata begins, or where the line of sight leaves
    the DEM: the core's `skyline_end`) stands within half a pixel of the skyline, or where the terrain
    reaches the image's top edge (`skyline_row`, clamped to the image, at 0), so that the true skyline
    may lie beyond what the view holds; 0 elsewhere.
    """
    camera = scene.camera
    columns = np.arange(camera.image_width)
    azimuths = camera.column_azimuths()
    skyline_distance = np.asarray(skyline_distance, dtype=float)
    ground = scene.ground(skyline_distance[None, :].astype(np.float32), azimuths)[:, 0, :]
    foreground = np.fmin.reduce(distance, axis=0)  # NaN (sky, gaps) ignored; NaN where the column shows none
    return {
        "column": columns,
        "azimuth_deg": azimuths,
        "elevation_deg": np.degrees(np.arctan(np.asarray(skyline_tangent, dtype=float))),
        "distance_m": skyline_distance,
        "x": ground[0],
        "y": ground[1],
        "z": ground[2],
        "foreground_m": foreground.astype(float),
        "truncated": ((np.asarray(skyline_end) != 0) | (np.asarray(skyline_row) <= 0.0)).astype(np.int64),
    }


def write_horizon_csv(path: str, horizon: dict) -> str:
    """The horizon table as CSV (``HORIZON_FIELDS``; empty cells for NaN), with the .csvt of its columns'
    types, written atomically."""
    lines = [",".join(HORIZON_FIELDS)]
    for i in range(len(horizon["column"])):
        cells = []
        for name in HORIZON_FIELDS:
            value = float(horizon[name][i])
            if name in HORIZON_INTEGER_FIELDS:
                cells.append(str(int(value)))
            else:
                cells.append(repr(value) if math.isfinite(value) else "")  # shortest text that reads back exactly
        lines.append(",".join(cells))
    types = ["Integer" if name in HORIZON_INTEGER_FIELDS else "Real" for name in HORIZON_FIELDS]
    return raster_io.write_csv(path, "\n".join(lines) + "\n", types)


class NodeLattice:
    """Frame (x, y) of a coarse lattice of the window's nodes, `step` nodes apart and through its
    last row and column, exact (pyproj); the core takes every node between as bilinear in it
    (footprint.hpp's NodeLattice). The projection is smooth, so over a lattice spacing L the
    bilinear error is about L^2 / (8 R): 4 mm for 16 cells of 30 m (the renderer's own frame map
    errs likewise)."""

    def __init__(self, frame, shape, transform, step: int = 16):
        rows_n, cols_n = shape
        self.rows = np.unique(np.append(np.arange(0, rows_n, step), rows_n - 1)).astype(float)
        self.cols = np.unique(np.append(np.arange(0, cols_n, step), cols_n - 1)).astype(float)
        rr, cc = np.meshgrid(self.rows, self.cols, indexing="ij")
        t = transform
        fx, fy = frame.to_frame(t[0] + cc * t[1] + rr * t[2], t[3] + cc * t[4] + rr * t[5])
        self.x, self.y = np.asarray(fx, dtype=float), np.asarray(fy, dtype=float)

    def arrays(self) -> tuple:
        """(x, y, rows, cols), as ``_core.render(footprint_lattice=)`` and ``_core.footprint`` take them."""
        return self.x, self.y, self.rows, self.cols


LOCATE_FIELDS = ("distance_m", "azimuth_deg", "elevation_deg", "z", "on_sky", "on_gap")
LOCATE_FLAGS = ("on_sky", "on_gap")  # true or false; None (NaN in locate's arrays) where the pixel does not tell


def view_gaps(distance: np.ndarray, known: np.ndarray) -> tuple:
    """The gaps of a render, from the mask `known` of its view or classes raster (0 where the pixel is
    unknown terrain: ``raster_io.read_mask(..., of_its_own=False)``): (True where a pixel is a gap, the number of gaps, and the
    number of them at which `distance` shows terrain, which is 0 when both rasters are of one render)."""
    gaps = np.asarray(known) == 0
    return gaps, int(np.count_nonzero(gaps)), int(np.count_nonzero(gaps & np.isfinite(distance)))


def recorded_gaps(metadata: dict, shape) -> np.ndarray | None:
    """The gaps of a render that recorded it has none (its metadata's GAP_PIXELS is 0): no pixel of
    `shape` a gap, so that every pixel without a distance is sky; None where the render recorded gaps
    (its view or classes then tell where: :func:`view_gaps`) or recorded nothing (it wrote neither)."""
    return np.zeros(shape, dtype=bool) if metadata.get("GAP_PIXELS", "").strip() == "0" else None


def locate(camera, distance: np.ndarray, dem_path: str, dem_band: int, film_x, film_y, gaps=None) -> dict:
    """Points digitised on a view (film millimetres) back on the map.

    `camera` is a :class:`camera_metadata.RenderCamera`, `distance` the render's distance raster and
    `gaps` its gaps (:func:`view_gaps`), or None when they are not known. Each point takes the pixel it
    falls in: on the ground, its ground point is the pixel's map distance along the point's own line of
    sight (as ``OUTPUT_GROUND`` at pixel centres), with the DEM's bilinear height. The distance raster
    holds no distance for the sky nor for a gap (unknown terrain), which `gaps` tells apart: on a gap,
    ``on_gap`` is true and the point keeps the azimuth and elevation of its line of sight, with no
    ground position; on the sky, ``on_sky`` is true and the point keeps the azimuth of its line of
    sight and the elevation of that column's skyline (the top edge of its topmost ground pixel), with
    no ground position. Where the pixel does not tell (no distance and no `gaps`, or off the image),
    ``on_sky``, ``on_gap`` and ``elevation_deg`` are NaN, with the azimuth kept. Returns arrays: ``x``,
    ``y`` (NaN off the ground), and the ``LOCATE_FIELDS``.
    """
    col, row = camera.film_pixel(film_x, film_y)
    col, row = np.atleast_1d(col), np.atleast_1d(row)
    height, width = distance.shape
    ci = np.clip(np.floor(col).astype(np.int64), 0, width - 1)
    ri = np.clip(np.floor(row).astype(np.int64), 0, height - 1)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    d = np.where(inside, distance[ri, ci].astype(float), np.nan)
    on_ground = np.isfinite(d)
    told = on_ground | (inside & (gaps is not None))  # ground, or a pixel with no distance that gaps tell
    gap = ~on_ground & told & (np.asarray(gaps)[ri, ci] if gaps is not None else False)
    sky = ~on_ground & told & ~gap
    azimuth, elevation = camera.ray(col, row)
    azimuth, elevation = np.atleast_1d(azimuth).astype(float), np.atleast_1d(elevation).astype(float)
    elevation[~told] = np.nan
    ground = np.isfinite(distance)
    top = np.where(ground.any(axis=0), np.argmax(ground, axis=0), -1)
    for i in np.nonzero(sky)[0]:
        t = top[ci[i]]
        elevation[i] = camera.ray(col[i], float(t))[1] if t >= 0 else np.nan
    x = np.full(col.shape, np.nan)
    y = np.full(col.shape, np.nan)
    z = np.full(col.shape, np.nan)
    if on_ground.any():
        a = np.radians(azimuth[on_ground])
        gx, gy = camera.frame.from_frame(d[on_ground] * np.sin(a), d[on_ground] * np.cos(a))
        info = raster_io.describe(dem_path, dem_band)
        if frames.in_degrees(camera.frame.dem_crs):  # across a global grid's seam, its cells' longitudes
            gx = info.on_grid_longitudes(np.atleast_1d(gx))
        x[on_ground], y[on_ground] = gx, gy
        factor = raster_io.rendered_metres_per_unit(info)
        z[on_ground] = raster_io.bilinear_at(dem_path, dem_band, np.atleast_1d(gx), np.atleast_1d(gy), factor)
    return {"x": x, "y": y, "distance_m": d, "azimuth_deg": azimuth, "elevation_deg": elevation, "z": z,
            "on_sky": np.where(told, sky, np.nan), "on_gap": np.where(told, gap, np.nan)}


def located_points(located: dict) -> list:
    """The points of :func:`locate` one by one, as plain Python values: dicts of ``x``, ``y``
    and the ``LOCATE_FIELDS``, with None for NaN (no ground position, or a flag the pixel does not
    tell) and bool ``on_sky`` and ``on_gap``."""
    def plain(value):
        value = float(value)
        return None if math.isnan(value) else value

    def flag(value):
        value = plain(value)
        return None if value is None else bool(value)

    count = len(located.get("on_sky", ()))
    return [{"x": plain(located["x"][i]), "y": plain(located["y"][i]),
             **{name: flag(located[name][i]) if name in LOCATE_FLAGS else plain(located[name][i])
                for name in LOCATE_FIELDS}}
            for i in range(count)]


DRAPE_FADE = 0.6  # share of the sky's horizon colour in the farthest distance class (aerial perspective)
DRAPE_GAP = (128, 128, 128)  # colour of gaps in a draped view


def drape_light(shade_class):
    """Brightness factor of shade class s (1 dark .. 15 bright): 0.45 at s = 1, 1 at the middle
    class 8, 1.55 at s = 15, so that a drape keeps its own colours on ground lit as a plain slope is."""
    return 0.45 + 1.1 * (np.asarray(shade_class, dtype=float) - 1.0) / 14.0


def lit_colour(rgb, factor):
    """Colour channels `rgb` (0-255, float) lit by brightness `factor` (broadcast against them): c f
    where f <= 1; where f > 1, the gain c (f - 1) eased into the headroom 255 - c, as
    c + (255 - c) (1 - exp(-c (f - 1) / (255 - c))). That is c f while the gain is small against the
    headroom, and never reaches 255, so bright colours keep their differences between shade classes
    instead of being cut to white."""
    rgb = np.asarray(rgb, dtype=float)
    factor = np.broadcast_to(np.asarray(factor, dtype=float), rgb.shape)
    out = rgb * np.minimum(factor, 1.0)
    brighter = (factor > 1.0) & (rgb < 255.0)
    c, room = rgb[brighter], 255.0 - rgb[brighter]
    out[brighter] = c - room * np.expm1(-c * (factor[brighter] - 1.0) / room)
    return out


def drape(view: np.ndarray, mask, ground: np.ndarray, grids, table, distance=None) -> tuple:
    """An RGB picture of the view with the ground coloured by a raster (an orthophoto or a land-cover map).

    `grids` holds the drape resampled onto grids of the DEM's CRS, (colours, geotransform, start) each:
    colours (4, rows, cols) uint8 (R, G, B and 255 where the drape covers the cell;
    ``raster_io.read_rgb_on_grid``), and the map distance from which the grid serves (0 for the first;
    one grid a level of detail the view read, each from where it read it, by the pixels' `distance`).
    Each ground pixel takes the colour of the cell of its grid holding its ground point (``ground``: X, Y in
    the DEM's CRS), lit by ``drape_light`` of its shade class (``lit_colour``), blended toward the
    sky's horizon colour by ``DRAPE_FADE`` d / 15 for distance class d, as the palette fades. Ground
    the drape does not cover keeps the palette's colour; the sky keeps the palette's grades; gaps are
    ``DRAPE_GAP``. Returns the (H, W, 3) uint8 picture and the share of the ground pixels (those with
    a ground point) that the drape covers, None where the view shows no ground.
    """
    table = np.asarray(table, dtype=np.uint8)
    out = table[view].astype(float)
    ground_pixels = (view >= 16) & np.isfinite(ground[0])
    if len(grids) > 1 and distance is None:
        raise ValueError("drape: grids of several levels need the pixels' distance")
    x, y = ground[0][ground_pixels], ground[1][ground_pixels]
    starts = np.array([start for _, _, start in grids], dtype=float)
    which = (np.zeros(x.shape, dtype=np.int64) if len(grids) == 1 else
             np.searchsorted(starts, distance[ground_pixels], side="right") - 1)  # the last start reached
    covered = np.zeros(x.shape, dtype=bool)
    rgb = np.zeros((x.size, 3))
    for index, (colors, geotransform, _) in enumerate(grids):
        mine = np.flatnonzero(which == index)
        px, py = raster_io.geo_to_pixel(geotransform, x[mine], y[mine])
        rows_n, cols_n = colors.shape[1:]
        ci = np.floor(px).astype(np.int64)
        ri = np.floor(py).astype(np.int64)
        inside = (ci >= 0) & (ci < cols_n) & (ri >= 0) & (ri < rows_n)
        mine, ci, ri = mine[inside], ci[inside], ri[inside]
        held = colors[3, ri, ci] > 0
        covered[mine[held]] = True
        rgb[mine[held]] = colors[:3, ri[held], ci[held]].T
    values = view[ground_pixels][covered]
    rgb = rgb[covered]
    lit = lit_colour(rgb, drape_light(values // 16)[:, None])
    fade = (DRAPE_FADE * (values % 16) / 15.0)[:, None]
    horizon = table[0].astype(float)
    target = np.argwhere(ground_pixels)[covered]
    out[target[:, 0], target[:, 1]] = (1.0 - fade) * lit + fade * horizon
    if mask is not None:
        out[mask == 0] = DRAPE_GAP
    return np.round(out).astype(np.uint8), float(covered.mean()) if covered.size else None
