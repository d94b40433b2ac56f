"""Coordinate frames: points between CRSs, and the observer-centred frame.

The renderer works in one local metric frame: an azimuthal equidistant
projection centred on the observer, on the DEM's own datum. In it, the
direction from the observer to any point is its true (geodesic) azimuth, and
the distance from the origin is the geodesic distance on the ellipsoid
(Snyder 1987, Map Projections: A Working Manual, p. 191), so a geographic DEM is
never taken for metres and a projected one never distorts the view's geometry.

pyproj only; this module does not import qgis or GDAL.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import pyproj
from pyproj.crs import ProjectedCRS
from pyproj.crs.coordinate_operation import AzimuthalEquidistantConversion


def crs_of(definition) -> pyproj.CRS:
    """A pyproj CRS from WKT, 'EPSG:n', an EPSG integer or a pyproj CRS."""
    return pyproj.CRS.from_user_input(definition)


def transform_point(point, source, target) -> tuple[float, float]:
    """Point (x, y) from CRS `source` to CRS `target`, axis order x/east first."""
    source, target = crs_of(source), crs_of(target)
    if source == target:
        return float(point[0]), float(point[1])
    transformer = pyproj.Transformer.from_crs(source, target, always_xy=True)
    x, y = transformer.transform(float(point[0]), float(point[1]), errcheck=True)
    return float(x), float(y)


def transform_points(x, y, source, target):
    """Arrays of points (x, y) from CRS `source` to CRS `target`, axis order x/east first; inf where
    a point has no place in `target`."""
    source, target = crs_of(source), crs_of(target)
    if source == target:
        return np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    transformer = pyproj.Transformer.from_crs(source, target, always_xy=True)
    return transformer.transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))


def gaussian_radius(ellipsoid: pyproj.crs.Ellipsoid, latitude: float) -> float:
    """Gaussian mean radius of curvature sqrt(M N) at `latitude` (degrees), metres.

    M = a (1 - e^2) / W^3 and N = a / W with W = sqrt(1 - e^2 sin^2 phi)
    (Torge, Geodesy, eq. 4.20): the radius of the sphere that best fits the
    ellipsoid around the observer, used for the earth's curvature.
    """
    a = ellipsoid.semi_major_metre
    b = ellipsoid.semi_minor_metre
    e2 = 1.0 - (b * b) / (a * a)
    w = math.sqrt(1.0 - e2 * math.sin(math.radians(latitude)) ** 2)
    return a * math.sqrt(1.0 - e2) / (w * w)


@dataclass(frozen=True)
class ObserverFrame:
    """An azimuthal equidistant frame centred on the observer."""

    dem_crs: pyproj.CRS
    frame_crs: pyproj.CRS
    longitude: float
    latitude: float
    earth_radius: float
    origin_x: float = math.nan  # the observer's x in the DEM's CRS: longitudes come back within 180 degrees of it

    @functools.cached_property
    def _forward(self) -> pyproj.Transformer:
        # Built once a frame (about 15 ms each): a render maps many batches of points.
        return pyproj.Transformer.from_crs(self.dem_crs, self.frame_crs, always_xy=True)

    @functools.cached_property
    def _inverse(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(self.frame_crs, self.dem_crs, always_xy=True)

    def to_frame(self, x, y):
        """DEM-CRS coordinates (arrays or scalars) to frame metres (east, north)."""
        return self._forward.transform(x, y)

    def from_frame(self, x, y):
        """Frame metres (east, north) to DEM-CRS coordinates."""
        gx, gy = self._inverse.transform(x, y)
        if math.isfinite(self.origin_x) and in_degrees(self.dem_crs):
            # Longitudes are a circle: the one nearest the observer's, so that a view across the
            # antimeridian (or 0 on a 0-360 grid) stays one contiguous stretch of the DEM's x.
            # Only the longitudes more than 180 degrees away move, so that the others keep their bits.
            gx = np.asarray(gx, dtype=float)
            with np.errstate(invalid="ignore"):
                turned = self.origin_x + (gx - self.origin_x + 180.0) % 360.0 - 180.0
                gx = np.where(np.abs(gx - self.origin_x) > 180.0, turned, gx)
        return gx, gy

    def azimuth_to(self, x: float, y: float) -> tuple[float, float]:
        """True azimuth (degrees clockwise from north, 0 to 360) and map distance (metres)
        from the observer to DEM-CRS point (x, y)."""
        fx, fy = self.to_frame(x, y)
        return math.degrees(math.atan2(fx, fy)) % 360.0, math.hypot(fx, fy)


def in_degrees(crs: pyproj.CRS) -> bool:
    """True for a geographic CRS whose x (longitude) is in degrees."""
    if not crs.is_geographic:
        return False
    axes = crs.axis_info
    return bool(axes) and all("degree" in (axis.unit_name or "") for axis in axes[:2])


def observer_frame(dem_crs, x: float, y: float) -> ObserverFrame:
    """The observer-centred frame for an observer at (x, y) in `dem_crs`."""
    dem_crs = crs_of(dem_crs)
    geographic = dem_crs.geodetic_crs
    if geographic is None:
        raise ValueError("the DEM's CRS has no geodetic datum")
    to_geographic = pyproj.Transformer.from_crs(dem_crs, geographic, always_xy=True)
    longitude, latitude = to_geographic.transform(x, y, errcheck=True)
    frame_crs = ProjectedCRS(
        conversion=AzimuthalEquidistantConversion(latitude_natural_origin=latitude,
                                                  longitude_natural_origin=longitude),
        geodetic_crs=geographic,
        name="Perspective Relief observer frame",
    )
    radius = gaussian_radius(geographic.ellipsoid, latitude)
    return ObserverFrame(dem_crs, frame_crs, float(longitude), float(latitude), radius, float(x))


def wedge_outline(axis: float, half_angle: float, reach: float, spacing_degrees: float = 1.0):
    """Frame (x, y) of the outline of the view wedge: the observer and the arc at `reach`.

    `axis` and `half_angle` are degrees; the arc is sampled every `spacing_degrees`.
    """
    count = max(2, int(math.ceil(2.0 * half_angle / spacing_degrees)) + 1)
    azimuths = np.radians(np.linspace(axis - half_angle, axis + half_angle, count))
    xs = np.concatenate([[0.0], reach * np.sin(azimuths)])
    ys = np.concatenate([[0.0], reach * np.cos(azimuths)])
    return xs, ys
