"""Terrain change: two distance rasters of one camera, an existing and a proposed
terrain, compared pixel by pixel.

Each pixel gets a change class:

====  =====================================================================
 0    unchanged: both sky, or both terrain within the tolerance
 1    new terrain in front: the proposed terrain is nearer (a mound, a heap)
 2    terrain removed: the proposed terrain is farther (a cut, a pit)
 3    sky now hidden by terrain
 4    terrain now open to the sky
====  =====================================================================

Two distances D_e (existing) and D_p (proposed) differ when
|D_p - D_e| > max(tolerance_m, tolerance_relative * min(D_e, D_p)) (classify); a pixel
whose distances so differ is then told by the terrain under its two ground points, on
both DEMs (on_changed_ground): unchanged where neither height changed there.

numpy, the camera and the DEMs read through raster_io; this module does not import qgis.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from . import frames, limits, raster_io
from .camera_metadata import RenderCamera

UNCHANGED, NEARER, FARTHER, SKY_HIDDEN, SKY_OPENED = 0, 1, 2, 3, 4
CLASS_LABELS = {
    UNCHANGED: "unchanged",
    NEARER: "new terrain in front (a mound, a spoil heap)",
    FARTHER: "terrain removed, farther ground shows (a cut)",
    SKY_HIDDEN: "sky now hidden by terrain",
    SKY_OPENED: "terrain now open to the sky",
}
CLASS_COLORS = {
    UNCHANGED: (235, 235, 235),
    NEARER: (214, 96, 77),
    FARTHER: (67, 147, 195),
    SKY_HIDDEN: (140, 45, 4),
    SKY_OPENED: (153, 52, 148),   # purple: over the sky that replaces the terrain, a blue would not show
}
NODATA = 255
DEFAULT_TOLERANCE_M = 1.0
DEFAULT_TOLERANCE_RELATIVE = 0.001
SQUARE_DEGREES_PER_STERADIAN = (180.0 / math.pi) ** 2


@dataclass
class ChangeSummary:
    """How much of the view changes, and how its skyline moves."""

    changed_pixels: int
    changed_share: float            # of the image's pixels, 0-1
    changed_solid_angle_deg2: float
    class_pixels: dict              # class -> pixel count
    skyline_columns_moved: int
    skyline_max_rise_deg: float     # the largest rise of the skyline (>= 0)
    skyline_max_fall_deg: float     # the largest fall (>= 0)

    def as_dict(self) -> dict:
        out = {
            "CHANGED_PIXELS": self.changed_pixels,
            "CHANGED_SHARE": self.changed_share,
            "CHANGED_SOLID_ANGLE_DEG2": self.changed_solid_angle_deg2,
            "SKYLINE_COLUMNS_MOVED": self.skyline_columns_moved,
            "SKYLINE_MAX_RISE_DEG": self.skyline_max_rise_deg,
            "SKYLINE_MAX_FALL_DEG": self.skyline_max_fall_deg,
        }
        for value in (NEARER, FARTHER, SKY_HIDDEN, SKY_OPENED):
            out[f"CLASS_{value}_PIXELS"] = self.class_pixels.get(value, 0)
        return out


def classify(existing: np.ndarray, proposed: np.ndarray, tolerance_m=DEFAULT_TOLERANCE_M,
             tolerance_relative=DEFAULT_TOLERANCE_RELATIVE) -> np.ndarray:
    """The change class (uint8) of each pixel of two distance rasters (metres, NaN for sky)."""
    e = np.asarray(existing, dtype=np.float64)
    p = np.asarray(proposed, dtype=np.float64)
    if e.shape != p.shape:
        raise ValueError(f"the rasters differ in size: {e.shape} and {p.shape}")
    ground_e = np.isfinite(e)
    ground_p = np.isfinite(p)
    out = np.zeros(e.shape, dtype=np.uint8)
    both = ground_e & ground_p
    limit = np.maximum(tolerance_m, tolerance_relative * np.minimum(e[both], p[both]))
    delta = p[both] - e[both]
    classes = np.zeros(delta.shape, dtype=np.uint8)
    classes[delta < -limit] = NEARER
    classes[delta > limit] = FARTHER
    out[both] = classes
    out[~ground_e & ground_p] = SKY_HIDDEN
    out[ground_e & ~ground_p] = SKY_OPENED
    return out


# The change in height, metres, from which the terrain at a pixel's ground point counts as changed
# (an edited copy of a DEM holds its unchanged cells bit for bit: their difference is 0).
HEIGHT_TOLERANCE_M = 0.01
# Cells of each DEM read at most in one window to look up the heights under the pixels whose distance
# changed; points spread wider are read a block of raster_io.BILINEAR_BLOCK cells a side at a time, in at
# most HEIGHT_CHECK_BLOCKS blocks of each DEM.
HEIGHT_CHECK_CELLS = 1 << 25
HEIGHT_CHECK_BLOCKS = 4096


def ground_changes(existing: RenderCamera, proposed: RenderCamera, e: np.ndarray, p: np.ndarray, pixels):
    """How the terrain changed under the pixels (rows, cols) of `pixels`: (proposed less existing
    height at the ground point the existing render shows there, the same at the proposed render's), in
    metres, both DEMs read bilinearly as the renders read them (NaN off a DEM or by its nodata): in one
    window of each where it holds at most HEIGHT_CHECK_CELLS cells, else by the blocks that hold points;
    None where those are more than HEIGHT_CHECK_BLOCKS of a DEM."""
    rows, cols = (np.asarray(a) for a in pixels)
    points = [camera.point_at(cols + 0.5, rows + 0.5, d[rows, cols])[:2] for camera, d in ((existing, e), (proposed, p))]
    x = np.concatenate([points[0][0], points[1][0]])
    y = np.concatenate([points[0][1], points[1][1]])
    heights = []
    for camera in (existing, proposed):
        factor = raster_io.rendered_metres_per_unit(raster_io.describe(camera.dem, camera.dem_band))
        z = raster_io.heights_at(camera.dem, camera.dem_band, x, y, factor, HEIGHT_CHECK_CELLS)
        if z is None:
            z = raster_io.bilinear_at(camera.dem, camera.dem_band, x, y, factor, HEIGHT_CHECK_BLOCKS)
        if z is None:
            return None
        heights.append(z)
    change = heights[1] - heights[0]
    return change[:len(rows)], change[len(rows):]


def on_changed_ground(classes: np.ndarray, existing: RenderCamera, proposed: RenderCamera, e: np.ndarray,
                      p: np.ndarray, tolerance: float = HEIGHT_TOLERANCE_M) -> tuple:
    """`classes` (classify's) with the ground pixels whose distance changed told by the terrain under
    them (ground_changes), and whether that could be done (False: the points spread over more of a DEM's
    blocks than ground_changes reads, `classes` as they were). Two renders place a pixel's ground point
    by their own samples, within a fraction of a step, so behind a crest that a change moved the same
    unchanged ground can lie a few metres apart in them. A pixel whose ground points both lie where neither DEM's height changed (by `tolerance`)
    shows the same ground: unchanged. Of the others, one whose proposed ground point stands on raised
    terrain, and whose existing one lies on none lowered, is new terrain in front; one whose existing
    ground point lies on lowered terrain, and whose proposed one stands on none raised, terrain removed;
    the rest (both, or the change elsewhere on their lines of sight) keep the sign of the distance."""
    candidates = np.nonzero((classes == NEARER) | (classes == FARTHER))
    if not candidates[0].size:
        return classes, True
    changes = ground_changes(existing, proposed, e, p, candidates)
    if changes is None:
        return classes, False
    at_existing, at_proposed = changes
    with np.errstate(invalid="ignore"):
        same = (np.abs(at_existing) <= tolerance) & (np.abs(at_proposed) <= tolerance)  # NaN: not same
        raised = at_proposed > tolerance
        lowered = at_existing < -tolerance
    told = classes[candidates].copy()
    told[raised & ~lowered] = NEARER
    told[lowered & ~raised] = FARTHER
    told[same] = UNCHANGED
    out = classes.copy()
    out[candidates] = told
    return out, True


def skyline_elevation(camera: RenderCamera, distance: np.ndarray) -> np.ndarray:
    """Elevation (degrees) of each column's skyline: the top edge of its topmost terrain pixel, or the
    bottom edge of the image where the column holds no terrain."""
    ground = np.isfinite(np.asarray(distance))
    height, width = ground.shape
    top = np.where(ground.any(axis=0), np.argmax(ground, axis=0), height).astype(float)
    _, elevation = camera.ray(np.arange(width) + 0.5, top)
    return elevation


def summarise(camera: RenderCamera, existing: np.ndarray, proposed: np.ndarray, classes: np.ndarray) -> ChangeSummary:
    changed = classes != UNCHANGED
    solid = camera.pixel_solid_angle()
    rise = skyline_elevation(camera, proposed) - skyline_elevation(camera, existing)
    moved = np.abs(rise) > 1e-9
    return ChangeSummary(
        changed_pixels=int(changed.sum()),
        changed_share=float(changed.mean()),
        changed_solid_angle_deg2=float(solid[changed].sum() * SQUARE_DEGREES_PER_STERADIAN),
        class_pixels={int(v): int((classes == v).sum()) for v in CLASS_LABELS},
        skyline_columns_moved=int(moved.sum()),
        skyline_max_rise_deg=float(max(0.0, rise.max())) if rise.size else 0.0,
        skyline_max_fall_deg=float(max(0.0, -rise.min())) if rise.size else 0.0,
    )


def class_colors() -> np.ndarray:
    """The colour table of the change raster (256 entries; unused ones grey)."""
    table = np.full((256, 3), 128, dtype=np.uint8)
    for value, color in CLASS_COLORS.items():
        table[value] = color
    return table


def sampling_differences(existing: dict, proposed: dict) -> list:
    """(option, existing's value, proposed's) of each sampling option in which two renders' metadata
    (their SAMPLING, 'key=value, ...') differ, numbers compared as numbers ('8' is '8.0'); an option
    that one of them does not record (an older render's) is not taken for a difference, nor is
    lod_relief where both read at the same lod_pixels (they read the same levels then), nor are
    lod_pixels and lod_relief where neither read levels of detail (lod False, as a render with a
    footprint reads: see api._geometry). Their far
    terrain may then differ by fractions of a pixel where nothing changed (lod_pixels, lowered where a
    DEM's relief calls for it, above all)."""
    def options(metadata):
        parts = (part.partition("=") for part in str(metadata.get("SAMPLING", "")).split(", ") if "=" in part)
        return {name.strip(): value.strip() for name, _, value in parts}

    def same(a, b):
        try:
            return float(a) == float(b)
        except ValueError:
            return a == b

    a, b = options(existing), options(proposed)
    differing = [(name, a[name], b[name]) for name in sorted(set(a) & set(b)) if not same(a[name], b[name])]
    if "lod_pixels" in a and "lod_pixels" in b and same(a["lod_pixels"], b["lod_pixels"]):
        differing = [entry for entry in differing if entry[0] != "lod_relief"]
    if a.get("lod") == "False" and b.get("lod") == "False":  # no levels of detail: neither reads by them
        differing = [entry for entry in differing if entry[0] not in ("lod_pixels", "lod_relief")]
    return differing


def level_sources(metadata: dict) -> dict:
    """{level: 'overview' or 'cells'} of the levels of detail a render read apart, as its DEM_READ says
    ('level 1 (2 x 2 cells a node) from 11268 m to 22716 m: the DEM's overview; ...'): from the DEM's
    overviews (resampled or not), or from its cells (level 0, and levels averaged from them). Empty for
    a render of one window."""
    found = re.findall(r"level (\d+) \([^)]*\) from [-\d.]+ m to [-\d.]+ m: ([^;]*)", str(metadata.get("DEM_READ", "")))
    return {int(level): "overview" if "overview" in source else "cells"
            for level, source in found if "not read" not in source}


def read_warning(existing: dict, proposed: dict, existing_key: str, proposed_key: str) -> str:
    """What to tell of two renders that read a level of detail, one from its DEM's overviews and the
    other from its DEM's cells (level_sources), and how to mend it; "" where none did. An overview's
    means are its maker's (GDAL's, nodata left out, rounded for integer DEMs), not quite the levels'
    own, and an overview built before the cells changed shows the terrain as it was."""
    a, b = level_sources(existing), level_sources(proposed)
    levels = sorted(k for k in set(a) & set(b) if a[k] != b[k])
    if not levels:
        return ""
    words = {"overview": "its DEM's overviews", "cells": "its DEM's cells"}
    told = []
    for source in ("cells", "overview"):  # the proposed render's source, the existing one's the other
        group = [str(k) for k in levels if b[k] == source]
        if group:
            other = "overview" if source == "cells" else "cells"
            told.append(f"level{'s' if len(group) > 1 else ''} of detail {', '.join(group)} from {words[source]}, "
                        f"and {existing_key} from {words[other]}")
    return (f"{proposed_key}: read {'; and '.join(told)}, so far terrain may differ where nothing changed; give "
            "both DEMs overviews built alike from their cells as they are now (gdaladdo -r average), or neither")


# The Processing parameters of the sampling options a render records (its SAMPLING metadata): the numbers'
# from the parameter table, and the relief switch; the others are the Python API's (sampling={...}).
SAMPLING_PARAMETERS = {**{p.sampling_option: p.key for p in limits.PARAMETERS.values() if p.sampling_option},
                       "lod_relief": "SAMPLING_LOD_RELIEF"}  # a switch (perspective:render's), not a number


def grid_difference(existing_dem: str, proposed_dem: str) -> str:
    """How the proposed DEM's grid differs from the existing one's (cell size, alignment, CRS), as the
    files say, or '' when they are alike or either cannot be read: a proposal on another grid differs
    everywhere by its resampling, the observer's ground among it."""
    try:
        a, b = raster_io.describe(existing_dem), raster_io.describe(proposed_dem)
    except raster_io.RasterError:
        return ""
    ga, gb = a.geotransform, b.geotransform
    told = []
    if not (math.isclose(ga[1], gb[1], rel_tol=1e-9) and math.isclose(ga[5], gb[5], rel_tol=1e-9)
            and ga[2] == gb[2] and ga[4] == gb[4]):
        told.append(f"cells {abs(gb[1]):g} x {abs(gb[5]):g} instead of {abs(ga[1]):g} x {abs(ga[5]):g}")
    else:
        shift_x = ((gb[0] - ga[0]) / ga[1]) % 1.0
        shift_y = ((gb[3] - ga[3]) / ga[5]) % 1.0
        if min(shift_x, 1 - shift_x) > 1e-6 or min(shift_y, 1 - shift_y) > 1e-6:
            told.append(f"cell edges shifted by {min(shift_x, 1 - shift_x) * abs(ga[1]):g} and "
                        f"{min(shift_y, 1 - shift_y) * abs(ga[5]):g} in x and y")
    if a.crs_wkt and b.crs_wkt and not frames.crs_of(a.crs_wkt).equals(frames.crs_of(b.crs_wkt)):
        told.append("another CRS")
    return "; ".join(told)


def sampling_warning(differing: list, existing_key: str, proposed_key: str) -> str:
    """What to tell of two renders sampled otherwise (sampling_differences) and how to mend it: where one
    read levels of detail and the other did not, render both with a footprint or both without; else
    render again the one whose levels of detail are the coarser with the other's SAMPLING_LOD_PIXELS
    and the relief rule off (on, a render lowers lod_pixels where its DEM's relief calls for it, so that
    asking for the other's value need not give it), which also mends a difference in the rule itself;
    and both with the same other options."""
    def named(option):
        return SAMPLING_PARAMETERS.get(option, f"sampling option {option} (the Python API's)")

    def told(name, a, b):
        if name == "lod":  # off in a render with a footprint, on by default
            return f"levels of detail {'on' if b == 'True' else 'off'} instead of {'on' if a == 'True' else 'off'}"
        return f"{named(name)} {b} instead of {a}"

    described = "; ".join(told(name, a, b) for name, a, b in differing)
    fixes, others = [], []
    levels_mended = False
    if any(name == "lod" for name, _, _ in differing):
        # One read levels of detail and the other did not (a render with a footprint does not): the fix is
        # to read both alike; lod_pixels and lod_relief matter only to the one that read levels.
        fixes.append("render both with OUTPUT_FOOTPRINT, or both without it (a render with a footprint reads the "
                     "terrain at full resolution, without levels of detail, as the Python API's sampling lod False "
                     "does)")
        levels_mended = True
        differing = [entry for entry in differing if entry[0] not in ("lod", "lod_pixels")]
    for name, a, b in differing:
        if name == "lod_pixels":
            try:
                ours, theirs = float(a), float(b)
            except ValueError:
                others.append(named(name))
                continue
            coarser, finer = (existing_key, theirs) if ours > theirs else (proposed_key, ours)
            fixes.append(f"render {coarser} again with SAMPLING_LOD_PIXELS {finer:g} and SAMPLING_LOD_RELIEF false, so "
                         "that it reads the levels the other read")
            levels_mended = True
    for name, a, b in differing:
        if name != "lod_pixels" and not (name == "lod_relief" and levels_mended):
            others.append(named(name))
    if others:
        fixes.append(f"render both with the same {', '.join(others)}")
    return (f"{proposed_key}: was sampled otherwise than {existing_key} ({described}), so far terrain may differ by "
            f"fractions of a pixel where nothing changed; {'; and '.join(fixes)}")
