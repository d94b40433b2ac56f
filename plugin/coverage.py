"""How much of a render shows terrain, and the warnings of a mostly empty view.

A DEM of a single cell, or a reach that ends before the ground comes into the
picture (``MAX_DISTANCE=1``), is no error: the render runs and the image is
mostly sky. These are the words that say so, with the parameter to change; the
algorithm passes them to ``feedback.pushWarning`` and the metadata keeps them.

numpy only; this module does not import qgis.
"""
from __future__ import annotations

import math

import numpy as np

from . import palette

# Below this share of the image under the horizon showing terrain (or gaps), the view is called mostly empty.
LEAST_GROUND_BELOW_HORIZON = 0.5


def ground_mask(view=None, distance=None, classes=None, mask=None) -> np.ndarray | None:
    """True where a pixel shows terrain or a gap (unknown terrain), False for the sky;
    None when no output was computed."""
    if classes is not None:
        return classes >= 1  # 1-16 the classes, 255 a gap
    unknown = (mask == 0) if mask is not None else False
    if distance is not None:
        return np.isfinite(distance) | unknown
    if view is not None:
        return (view >= palette.DISTANCE_CLASSES) | unknown
    return None


def nearest_ground_in_view(observer_height: float, focal_length: float, film_height: float) -> float:
    """Distance (m) at which flat ground at the observer's foot enters the image's bottom edge."""
    return observer_height * focal_length / (0.5 * film_height)


def assess(ground: np.ndarray | None, *, dem_size, max_distance: float, reach: float, observer_height: float,
           focal_length: float, film_height: float) -> tuple[dict, list[str]]:
    """Metadata facts and warnings ('KEY: what happened; what to do') of a render.

    `ground` is :func:`ground_mask` of its outputs, `dem_size` the DEM's (width,
    height) in cells, `reach` how far the march went (the lesser of
    MAX_DISTANCE and the DEM's farthest point).
    """
    facts, warnings = {}, []
    width, height = dem_size
    if width < 2 or height < 2:
        warnings.append(f"DEM: has only {width} x {height} cell(s), which show no terrain beyond the observer's "
                        "own cell; give a DEM that covers the view")
    if ground is None or ground.size == 0:
        return facts, warnings
    rows = ground.shape[0]
    below = ground[rows // 2:, :]
    share = float(np.count_nonzero(ground)) / ground.size
    share_below = float(np.count_nonzero(below)) / below.size if below.size else 0.0
    facts["GROUND_PIXELS_PERCENT"] = f"{100.0 * share:.2f}"
    if warnings or share_below >= LEAST_GROUND_BELOW_HORIZON:
        return facts, warnings
    what = ("no terrain at all" if share == 0.0 else
            f"terrain in only {100.0 * share_below:.1f} % of the image below the horizon")
    if max_distance <= reach * (1.0 + 1e-9):
        nearest = nearest_ground_in_view(observer_height, focal_length, film_height)
        hint = (f"; flat ground enters the image's bottom edge {nearest:.3g} m from an eye "
                f"{observer_height:g} m up" if math.isfinite(nearest) else "")
        warnings.append(f"MAX_DISTANCE: the view ends {max_distance:g} m from the observer and shows {what}{hint}; "
                        "raise MAX_DISTANCE")
    else:
        warnings.append(f"DEM: the DEM's farthest point is {reach:.0f} m from the observer, short of MAX_DISTANCE, "
                        f"and the view shows {what}; "
                        "give a DEM that covers the view out to MAX_DISTANCE")
    return facts, warnings
