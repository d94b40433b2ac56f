"""The ranges of the numeric parameters: one table that the Processing
algorithm declares and the Python API enforces, with the same words.

The standard library only; this module does not import qgis.
"""
from __future__ import annotations

# Processing key: (description, minimum, maximum).
NUMBERS = {
    "OBSERVER_HEIGHT": ("Observer height above the ground (m)", 0.0, 100000.0),
    "AZIMUTH": ("Azimuth of view, degrees from true north", -360.0, 360.0),
    "FOCAL_LENGTH": ("Focal length (mm)", 0.1, 100000.0),
    "FILM_WIDTH": ("Film width (mm)", 0.1, 10000.0),
    "FILM_HEIGHT": ("Film height (mm)", 0.1, 10000.0),
    "HORIZONTAL_FOV": ("Panorama width (degrees)", 0.1, 360.0),
    "IMAGE_WIDTH": ("Image width (pixels)", 1, 100000),
    "MAX_DISTANCE": ("Maximum distance (m)", 0.1, 10000000.0),
    "REFRACTION": ("Refraction coefficient", -0.99, 0.99),
    "LIGHT_AZIMUTH": ("Light azimuth, degrees (empty: 45 left of the view)", -360.0, 360.0),
    "LIGHT_ALTITUDE": ("Light altitude, degrees", 0.0, 90.0),
    "SAMPLING_GROWTH": ("Sampling: step growth (pixel angles)", 0.01, 100.0),
    "SAMPLING_MIN_STEP": ("Sampling: minimum step (m)", 0.001, 10000.0),
    "SAMPLING_MAX_STEP": ("Sampling: maximum step, in DEM cells", 0.01, 100.0),
}


def out_of_range(key: str, value: float) -> str | None:
    """The message for `value` of parameter `key` outside its range (the key itself not included),
    or None when it is inside."""
    description, minimum, maximum = NUMBERS[key]
    if minimum <= value <= maximum:
        return None
    return f"{value:g} is out of range; give a value from {minimum:g} to {maximum:g} ({description})"
