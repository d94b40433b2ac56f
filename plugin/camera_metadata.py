"""The camera contract: every raster that ``perspective:render`` writes carries its
camera in its GDAL metadata, and downstream algorithms read it from there.

:class:`RenderCamera` is that camera, read back from a raster (or from the
metadata dictionary of a render). It projects points of the DEM's CRS (x, y
and an absolute elevation z) into continuous image coordinates and film
millimetres, and takes a pixel back to the azimuth and elevation of its line of
sight. Both projections of the renderer are supported:

* ``planar`` (the paper's frame camera): with a the axis azimuth and (fx, fy)
  the observer frame's metres east and north, the depth along the axis is
  u = fx sin a + fy cos a and the offset to the right v = fx cos a - fy sin a;
  film x = f v / u and film y = f dz / u.
* ``cylindrical`` (a panorama): film x = f * wrap(azimuth - a), in radians in
  [-pi, pi), and film y = f dz / d, d the horizontal map distance.

In both, dz = z - (ground + observer height) - drop, with the drop
(1 - k) d^2 / (2R) of curvature and refraction when the render had CURVATURE
yes, and image col = W/2 + x/p, row = H/2 - y/p (p the pixel side in mm; pixel
centres at +0.5, row 0 at the top). All geometry is in double precision,
relative to the observer, in the observer-centred azimuthal equidistant frame
of :mod:`perspective_relief.frames`, so azimuths are true and distances geodesic.

GDAL, pyproj and numpy only; this module does not import qgis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import frames, raster_io
from .api import ParameterError

# The keys a render writes and a camera needs; PROJECTION (default planar),
# HORIZONTAL_FOV_DEG (needed for cylindrical) and REACH (default MAX_DISTANCE) are
# read when present.
REQUIRED_KEYS = ("DEM", "DEM_BAND", "DEM_CRS", "OBSERVER_X", "OBSERVER_Y", "OBSERVER_GROUND_HEIGHT",
                 "OBSERVER_HEIGHT", "AZIMUTH", "FOCAL_LENGTH_MM", "FILM_WIDTH_MM", "FILM_HEIGHT_MM",
                 "IMAGE_WIDTH", "IMAGE_HEIGHT", "PIXEL_MM", "MAX_DISTANCE", "DISTANCE_BREAKS", "CURVATURE",
                 "REFRACTION", "EARTH_RADIUS")
PROJECTIONS = ("planar", "cylindrical")
NEAR_PLANE = 1.0  # metres along the axis: a planar camera draws nothing nearer (nor behind it)


def _wrap(angle):
    """Angle (radians, array or scalar) wrapped into [-pi, pi)."""
    return (np.asarray(angle, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def _layout(bands: int, kind: str) -> str:
    """A raster's bands as its refusals name them: '1 band of Byte', '3 bands of Float64'."""
    return f"{bands} band{'s' if bands != 1 else ''} of {kind}"


@dataclass(frozen=True)
class RenderCamera:
    """The camera of a render, as its rasters' metadata record it.

    Lengths on the film are millimetres, on the ground metres; angles degrees,
    azimuths clockwise from true north. `source` is the raster it was read from.
    `max_distance` is the distance the render was asked to reach (MAX_DISTANCE),
    `reach` the distance it marched (REACH: max_distance clipped to the DEM's
    farthest point); nothing farther than the reach is drawn.
    """

    dem: str
    dem_band: int
    dem_crs: str
    observer_x: float
    observer_y: float
    ground_height: float
    observer_height: float
    azimuth: float
    focal_length: float
    film_width: float
    film_height: float
    image_width: int
    image_height: int
    pixel_mm: float
    max_distance: float
    distance_breaks: tuple
    curvature: bool
    refraction: float
    earth_radius: float
    projection: str = "planar"
    horizontal_fov: float = float("nan")
    reach: float = float("nan")
    source: str = field(default="", compare=False)
    _frame: list = field(default_factory=list, repr=False, compare=False)

    # --- reading -----------------------------------------------------------------------------

    @classmethod
    def from_raster(cls, path, key: str = "DISTANCE") -> "RenderCamera":
        """The camera recorded in raster `path`; errors name the Processing parameter `key`."""
        try:
            metadata = raster_io.read_metadata(str(path))
        except raster_io.RasterError as error:
            raise ParameterError(key, f"{str(error).rstrip('.')}; give a raster written by perspective:render") \
                from None
        return cls.from_metadata(metadata, key=key, source=str(path))

    @classmethod
    def from_distance_raster(cls, path, key: str = "DISTANCE") -> "RenderCamera":
        """The camera recorded in `path`, once it is known to be a render's distance raster: the view
        and the classes carry the same camera, but their bands are bytes, palette indices and classes."""
        camera = cls.from_raster(path, key=key)
        bands, kind = raster_io.band_layout(str(path))
        if bands != 1 or kind not in ("Float32", "Float64"):
            raise ParameterError(key, f"{path} is not a distance raster ({_layout(bands, kind)}, where a render's "
                                      "distance is one band of Float32: a view, classes or ground raster carries the "
                                      "same camera); give the OUTPUT_DISTANCE of perspective:render")
        return camera

    @classmethod
    def from_view_raster(cls, path, key: str = "VIEW") -> "RenderCamera":
        """The camera recorded in `path`, once it is known to be a view raster: a render's (one Byte band of
        palette indices with its colour table) or an image an overlay drew on one (three Byte bands, red,
        green and blue), not a distance or ground raster, which carry the same camera."""
        camera = cls.from_raster(path, key=key)
        bands, kind = raster_io.band_layout(str(path))
        paletted = bands == 1 and kind == "Byte" and raster_io.read_colors(str(path)) is not None
        if not (paletted or (bands == 3 and kind == "Byte")):
            layout = _layout(bands, kind) + (", no colour table" if bands == 1 and kind == "Byte" else "")
            raise ParameterError(key, f"{path} is not a view raster ({layout}, where a render's view is one band of "
                                      "Byte with its palette, and an overlay's image three of Byte: a distance or "
                                      "ground raster carries the same camera); give the OUTPUT_VIEW of "
                                      "perspective:render, or the OUTPUT_IMAGE of perspective:overlay")
        return camera

    @classmethod
    def from_metadata(cls, metadata: dict, key: str = "DISTANCE", source: str = "") -> "RenderCamera":
        """The camera of a metadata dictionary (the GDAL metadata of a render's output)."""
        where = source or "the raster"
        missing = [name for name in REQUIRED_KEYS if str(metadata.get(name, "")).strip() == ""]
        if len(missing) == len(REQUIRED_KEYS):
            raise ParameterError(key, f"{where} has no camera metadata; give a distance raster written by "
                                      "perspective:render")
        if missing:
            raise ParameterError(key, f"{where} lacks the camera metadata {', '.join(missing)}; give a raster "
                                      "written by perspective:render, unedited")

        def number(name, integer=False):
            text = str(metadata[name]).strip()
            try:
                value = int(text) if integer else float(text)
            except ValueError:
                raise ParameterError(key, f"{where} has an unreadable camera setting {name}={text!r}; give a "
                                          "raster written by perspective:render") from None
            if not math.isfinite(value):
                raise ParameterError(key, f"{where} has a camera setting {name}={text!r} that is not finite")
            return value

        projection = str(metadata.get("PROJECTION", "") or "planar").strip().lower()
        if projection not in PROJECTIONS:
            raise ParameterError(key, f"{where} has PROJECTION={projection!r}; this version reads "
                                      f"{' or '.join(PROJECTIONS)}")
        fov = number("HORIZONTAL_FOV_DEG") if str(metadata.get("HORIZONTAL_FOV_DEG", "")).strip() else math.nan
        if projection == "cylindrical" and not math.isfinite(fov):
            raise ParameterError(key, f"{where} is a cylindrical render without HORIZONTAL_FOV_DEG; give a raster "
                                      "written by perspective:render")
        reach = number("REACH") if str(metadata.get("REACH", "")).strip() else number("MAX_DISTANCE")
        try:
            breaks = tuple(float(b) for b in str(metadata["DISTANCE_BREAKS"]).split(",") if b.strip())
        except ValueError:
            raise ParameterError(key, f"{where} has unreadable DISTANCE_BREAKS") from None
        camera = cls(
            dem=str(metadata["DEM"]), dem_band=number("DEM_BAND", integer=True), dem_crs=str(metadata["DEM_CRS"]),
            observer_x=number("OBSERVER_X"), observer_y=number("OBSERVER_Y"),
            ground_height=number("OBSERVER_GROUND_HEIGHT"), observer_height=number("OBSERVER_HEIGHT"),
            azimuth=number("AZIMUTH"), focal_length=number("FOCAL_LENGTH_MM"), film_width=number("FILM_WIDTH_MM"),
            film_height=number("FILM_HEIGHT_MM"), image_width=number("IMAGE_WIDTH", integer=True),
            image_height=number("IMAGE_HEIGHT", integer=True), pixel_mm=number("PIXEL_MM"),
            max_distance=number("MAX_DISTANCE"), distance_breaks=breaks,
            curvature=str(metadata["CURVATURE"]).strip().lower() in ("yes", "true", "1"),
            refraction=number("REFRACTION"), earth_radius=number("EARTH_RADIUS"), projection=projection,
            horizontal_fov=fov, reach=reach, source=source)
        if camera.focal_length <= 0 or camera.pixel_mm <= 0 or camera.image_width < 1 or camera.image_height < 1:
            raise ParameterError(key, f"{where} has a camera with no extent (FOCAL_LENGTH_MM, PIXEL_MM, "
                                      "IMAGE_WIDTH, IMAGE_HEIGHT must be positive)")
        return camera

    # --- derived -----------------------------------------------------------------------------

    @property
    def frame(self) -> frames.ObserverFrame:
        """The observer-centred azimuthal equidistant frame (built once, on first use)."""
        if not self._frame:
            self._frame.append(frames.observer_frame(self.dem_crs, self.observer_x, self.observer_y))
        return self._frame[0]

    def _transformers(self):
        if len(self._frame) < 2:
            frame = self.frame
            self._frame.append(frames.transformer(frame.dem_crs, frame.frame_crs))
            self._frame.append(frames.transformer(frame.frame_crs, frame.dem_crs))
        return self._frame[1], self._frame[2]

    def to_frame(self, x, y):
        """DEM-CRS coordinates to frame metres (east, north), through a transformer built once."""
        return self._transformers()[0].transform(x, y)

    def from_frame(self, fx, fy):
        """Frame metres (east, north) to DEM-CRS coordinates."""
        return self._transformers()[1].transform(fx, fy)

    @property
    def eye_elevation(self) -> float:
        """Absolute elevation of the eye: ground under the observer plus the observer height, metres."""
        return self.ground_height + self.observer_height

    @property
    def pixel_angle(self) -> float:
        """Angle of one pixel at the principal point, radians."""
        return self.pixel_mm / self.focal_length

    def drop(self, distance):
        """Apparent drop of a point at horizontal distance `distance` (m) below the eye's level, metres."""
        d = np.asarray(distance, dtype=float)
        if not self.curvature:
            return np.zeros_like(d)
        return (1.0 - self.refraction) * d * d / (2.0 * self.earth_radius)

    def film_geotransform(self) -> tuple:
        """GDAL geotransform of the image in film millimetres: principal point (0, 0), y up."""
        p = self.pixel_mm
        return (-0.5 * self.image_width * p, p, 0.0, 0.5 * self.image_height * p, 0.0, -p)

    # --- projection --------------------------------------------------------------------------

    def project(self, x, y, z):
        """Image (col, row), horizontal distance (m) and an in-front flag of DEM-CRS points (x, y, z absolute).

        Columns and rows are continuous (pixel centres at +0.5). For a planar
        camera a point is in front when its depth along the axis is at least
        NEAR_PLANE; col and row are NaN where it is not. A cylindrical camera
        has every point but the observer's own in front.
        """
        fx, fy = self.to_frame(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return self.project_frame(fx, fy, z)

    def project_frame(self, fx, fy, z):
        """As :meth:`project`, for points given in frame metres (east, north) and absolute z."""
        film_x, film_y, distance, in_front = self.film_frame(fx, fy, z)
        p = self.pixel_mm
        return 0.5 * self.image_width + film_x / p, 0.5 * self.image_height - film_y / p, distance, in_front

    def film(self, x, y, z):
        """Film millimetres (x right, y up, principal point at 0, 0), distance and in-front flag of DEM-CRS points."""
        fx, fy = self.to_frame(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return self.film_frame(fx, fy, z)

    def film_frame(self, fx, fy, z):
        """As :meth:`film`, for points given in frame metres."""
        fx = np.asarray(fx, dtype=float)
        fy = np.asarray(fy, dtype=float)
        distance = np.hypot(fx, fy)
        dz = np.asarray(z, dtype=float) - self.eye_elevation - self.drop(distance)
        f = self.focal_length
        a = math.radians(self.azimuth)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.projection == "planar":
                u = fx * math.sin(a) + fy * math.cos(a)
                v = fx * math.cos(a) - fy * math.sin(a)
                in_front = u >= NEAR_PLANE
                film_x = np.where(in_front, f * v / u, np.nan)
                film_y = np.where(in_front, f * dz / u, np.nan)
            else:
                in_front = distance > 0.0
                film_x = np.where(in_front, f * _wrap(np.arctan2(fx, fy) - a), np.nan)
                film_y = np.where(in_front, f * dz / distance, np.nan)
        return film_x, film_y, distance, in_front

    def depth_frame(self, fx, fy):
        """Depth along the optical axis (planar) of frame points, metres; the distance for a cylindrical camera."""
        a = math.radians(self.azimuth)
        if self.projection == "planar":
            return np.asarray(fx, dtype=float) * math.sin(a) + np.asarray(fy, dtype=float) * math.cos(a)
        return np.hypot(fx, fy)

    def angles_frame(self, fx, fy, z):
        """True azimuth (0-360) and apparent elevation (degrees, curvature and refraction applied) of frame points."""
        fx = np.asarray(fx, dtype=float)
        fy = np.asarray(fy, dtype=float)
        distance = np.hypot(fx, fy)
        dz = np.asarray(z, dtype=float) - self.eye_elevation - self.drop(distance)
        return np.degrees(np.arctan2(fx, fy)) % 360.0, np.degrees(np.arctan2(dz, distance))

    # --- back from the image -----------------------------------------------------------------

    def pixel_film(self, col, row):
        """Film millimetres of continuous image coordinates."""
        p = self.pixel_mm
        return ((np.asarray(col, dtype=float) - 0.5 * self.image_width) * p,
                (0.5 * self.image_height - np.asarray(row, dtype=float)) * p)

    def film_pixel(self, film_x, film_y):
        """Continuous image coordinates of film millimetres."""
        p = self.pixel_mm
        return (0.5 * self.image_width + np.asarray(film_x, dtype=float) / p,
                0.5 * self.image_height - np.asarray(film_y, dtype=float) / p)

    def ray(self, col, row):
        """True azimuth (0-360) and apparent elevation (degrees) of the line of sight through (col, row).

        The elevation is that of the ray above the eye's level; a point at
        horizontal distance d on it lies tan(elevation) d + drop(d) above the eye.
        """
        x, y = self.pixel_film(col, row)
        f = self.focal_length
        if self.projection == "planar":
            azimuth = self.azimuth + np.degrees(np.arctan2(x, f))
            elevation = np.degrees(np.arctan2(y, np.hypot(x, f)))
        else:
            azimuth = self.azimuth + np.degrees(x / f)
            elevation = np.degrees(np.arctan2(y, f))
        return azimuth % 360.0, elevation

    def point_at(self, col, row, distance):
        """DEM-CRS (x, y) and absolute z of the point at horizontal distance `distance` along the ray of (col, row)."""
        azimuth, elevation = self.ray(col, row)
        d = np.asarray(distance, dtype=float)
        fx = d * np.sin(np.radians(azimuth))
        fy = d * np.cos(np.radians(azimuth))
        z = self.eye_elevation + d * np.tan(np.radians(elevation)) + self.drop(d)
        x, y = self.from_frame(fx, fy)
        return x, y, z

    def pixel_solid_angle(self):
        """Solid angle of each pixel, steradians, shape (image_height, image_width)."""
        col = np.arange(self.image_width) + 0.5
        row = np.arange(self.image_height) + 0.5
        x, y = self.pixel_film(col[np.newaxis, :], row[:, np.newaxis])
        f, p = self.focal_length, self.pixel_mm
        if self.projection == "planar":
            return p * p * f / (f * f + x * x + y * y) ** 1.5 * np.ones((self.image_height, 1))
        # Cylinder: a column spans p/f radians of azimuth; a row dy of film y = f tan(el) spans
        # d(sin el) = cos^3(el) dy / f.
        cos_el = np.cos(np.arctan2(y, f))
        return (p / f) ** 2 * cos_el ** 3 * np.ones((1, self.image_width))

    # --- comparing cameras -------------------------------------------------------------------

    def differences(self, other: "RenderCamera") -> list:
        """The camera settings in which `other` differs from this camera: (setting, this, other) tuples.

        The DEM itself may differ (that is what a comparison of terrains is
        for), but not where the eye stands, where it looks, nor the film.
        """
        found = []

        def close(a, b, tolerance):
            return abs(a - b) <= tolerance

        if frames.crs_of(self.dem_crs) != frames.crs_of(other.dem_crs):
            found.append(("DEM_CRS", self.dem_crs, other.dem_crs))
        scale = 1e-9 * max(1.0, abs(self.observer_x), abs(self.observer_y))
        for name, a, b, tolerance in (
                ("OBSERVER_X", self.observer_x, other.observer_x, scale),
                ("OBSERVER_Y", self.observer_y, other.observer_y, scale),
                ("OBSERVER_HEIGHT", self.observer_height, other.observer_height, 1e-6),
                ("OBSERVER_GROUND_HEIGHT", self.ground_height, other.ground_height, 1e-3),
                ("AZIMUTH", self.azimuth, other.azimuth, 1e-6),
                ("FOCAL_LENGTH_MM", self.focal_length, other.focal_length, 1e-9 * self.focal_length),
                ("FILM_WIDTH_MM", self.film_width, other.film_width, 1e-9 * self.film_width),
                ("FILM_HEIGHT_MM", self.film_height, other.film_height, 1e-9 * self.film_height),
                ("IMAGE_WIDTH", self.image_width, other.image_width, 0),
                ("IMAGE_HEIGHT", self.image_height, other.image_height, 0),
                ("MAX_DISTANCE", self.max_distance, other.max_distance, 1e-9 * self.max_distance),
                ("REFRACTION", self.refraction, other.refraction, 1e-9)):
            if not close(a, b, tolerance):
                found.append((name, a, b))
        if self.curvature != other.curvature:
            found.append(("CURVATURE", "yes" if self.curvature else "no", "yes" if other.curvature else "no"))
        if self.projection != other.projection:
            found.append(("PROJECTION", self.projection, other.projection))
        elif self.projection == "cylindrical" and not close(self.horizontal_fov, other.horizontal_fov, 1e-6):
            found.append(("HORIZONTAL_FOV_DEG", self.horizontal_fov, other.horizontal_fov))
        return found

    def described_differences(self, other: "RenderCamera") -> str:
        """The settings in which `other` differs, as 'NAME theirs instead of ours; ...' ('' for none)."""
        return "; ".join(f"{name} {_shown(b)} instead of {_shown(a)}" for name, a, b in self.differences(other))

    def require_same(self, other: "RenderCamera", key: str, reference_key: str) -> None:
        """Raise a :class:`ParameterError` on `key` naming each setting in which `other` differs."""
        described = self.described_differences(other)
        if described:
            raise ParameterError(key, f"was rendered with another camera than {reference_key}: {described}; render "
                                      "both with the same observer, observer height, direction, camera and reach")


def _shown(value) -> str:
    if isinstance(value, float):
        return f"{value:.10g}"
    text = str(value)
    return text if len(text) < 60 else text[:57] + "..."
