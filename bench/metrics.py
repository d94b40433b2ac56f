"""Error of a render against a reference render of the same camera.

Every function takes two RenderResult-like objects (anything with the
attributes used: ``skyline``, ``classes``, ``distance``, ``view`` and
``camera.image_height``) rendered with the same camera, the first the render
under test and the second the reference. numpy only.

Gaps (lines of sight that crossed nodata: class 255, NaN distance, view 0)
count as ground of their own class in ``class_change_fraction`` and drop out
of the distance and shade metrics, which need a distance or a shade.
"""
from __future__ import annotations

import numpy as np

DISTANCE_CLASSES = 16


def _height(result) -> int:
    return int(result.camera.image_height)


def _same_shape(name, a, b):
    if a is None or b is None:
        raise ValueError(f"both renders need '{name}'")
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        raise ValueError(f"'{name}' differs in shape: {a.shape} against the reference's {b.shape}")
    return a, b


def _classes(result):
    """Distance class image 1..16 (0 sky): ``classes``, or derived from ``view`` when absent."""
    if result.classes is not None:
        return np.asarray(result.classes)
    if result.view is not None:
        view = np.asarray(result.view)
        return np.where(view >= DISTANCE_CLASSES, view % DISTANCE_CLASSES + 1, 0)
    return None


def skyline_error(result, reference) -> tuple[float, float]:
    """(RMS, max) of the skyline difference in pixels, over columns where either render has terrain.

    A column has terrain when its skyline row is above the image's bottom edge
    (skyline < image height). Returns (0, 0) when neither render shows terrain.
    """
    sky, ref = _same_shape("skyline", result.skyline, reference.skyline)
    height = _height(reference)
    if _height(result) != height:
        raise ValueError(f"image heights differ: {_height(result)} against the reference's {height}")
    sky, ref = sky.astype(np.float64), ref.astype(np.float64)
    columns = (sky < height) | (ref < height)
    if not columns.any():
        return 0.0, 0.0
    diff = np.abs(sky[columns] - ref[columns])
    return float(np.sqrt(np.mean(diff ** 2))), float(diff.max())


def class_change_fraction(result, reference) -> float:
    """Fraction of ground pixels whose distance class differs from the reference's.

    Pixels are counted over the union of the two renders' ground (classes > 0),
    so ground that became sky and sky that became ground both count as changed;
    the denominator is that union. Returns 0 when neither render shows ground.
    """
    cls, ref = _same_shape("classes", _classes(result), _classes(reference))
    ground = (cls > 0) | (ref > 0)
    total = int(np.count_nonzero(ground))
    if total == 0:
        return 0.0
    return np.count_nonzero(ground & (cls != ref)) / total


def distance_relative_error(result, reference) -> tuple[float, float]:
    """(median, 95th percentile) of |d - d_ref| / d_ref over pixels that are ground in both renders.

    Ground means a finite distance. The percentile is numpy's linear
    interpolation. Returns (nan, nan) when no pixel is ground in both.
    """
    dist, ref = _same_shape("distance", result.distance, reference.distance)
    dist, ref = dist.astype(np.float64), ref.astype(np.float64)
    both = np.isfinite(dist) & np.isfinite(ref) & (ref > 0)
    if not both.any():
        return float("nan"), float("nan")
    rel = np.abs(dist[both] - ref[both]) / ref[both]
    return float(np.median(rel)), float(np.percentile(rel, 95))


def shade_change_fraction(result, reference) -> float:
    """Fraction of pixels that are ground in both renders whose shade class (view // 16) differs.

    Ground is a shade class above 0 (s = 0 is the sky). Returns 0 when no pixel
    is ground in both.
    """
    view, ref = _same_shape("view", result.view, reference.view)
    shade, ref_shade = view.astype(np.int32) // DISTANCE_CLASSES, ref.astype(np.int32) // DISTANCE_CLASSES
    both = (shade > 0) & (ref_shade > 0)
    total = int(np.count_nonzero(both))
    if total == 0:
        return 0.0
    return np.count_nonzero(both & (shade != ref_shade)) / total


def shade_change_against_pixel_means(result, supersampled, factor: int) -> float:
    """Fraction of the pixels of `result` whose shade class (view // 16) differs from the mean shade class of the `factor` x `factor` block of pixels of `supersampled` under it: a render of the same
    view with an image `factor` times as wide (and as high), so that each of its blocks covers one pixel
    of `result`. A camera's pixel takes the light of its whole footprint, which this mean stands for; a
    render that reads one point of the terrain a pixel (the exhaustive reference too) aliases it. A shade
    differs where it lies more than half a class from the mean (a mean halfway between two classes takes
    either). Counted over the pixels of `result` that are ground and whose block is all ground; 0 where
    there are none."""
    view, fine = np.asarray(result.view), np.asarray(supersampled.view)
    rows, cols = view.shape
    if fine.shape != (rows * factor, cols * factor):
        raise ValueError(f"'view' of the supersampled render is {fine.shape}, not {factor} times {view.shape}")
    shade = view.astype(np.int32) // DISTANCE_CLASSES
    blocks = (fine.astype(np.int32) // DISTANCE_CLASSES).reshape(rows, factor, cols, factor).transpose(0, 2, 1, 3)
    blocks = blocks.reshape(rows, cols, factor * factor)
    counted = (shade > 0) & (blocks > 0).all(axis=2)
    total = int(np.count_nonzero(counted))
    if total == 0:
        return 0.0
    off = np.abs(shade - blocks.mean(axis=2)) > 0.5
    return np.count_nonzero(counted & off) / total


def all_metrics(result, reference) -> dict:
    """Every metric above that both renders have the images for, by name; the others are NaN.

    Keys: skyline_rms_px, skyline_max_px, class_change, distance_rel_median,
    distance_rel_p95, shade_change.
    """
    nan = float("nan")
    out = dict(skyline_rms_px=nan, skyline_max_px=nan, class_change=nan, distance_rel_median=nan,
               distance_rel_p95=nan, shade_change=nan)
    out["skyline_rms_px"], out["skyline_max_px"] = skyline_error(result, reference)
    if _classes(result) is not None and _classes(reference) is not None:
        out["class_change"] = class_change_fraction(result, reference)
    if result.distance is not None and reference.distance is not None:
        out["distance_rel_median"], out["distance_rel_p95"] = distance_relative_error(result, reference)
    if result.view is not None and reference.view is not None:
        out["shade_change"] = shade_change_fraction(result, reference)
    return out
