"""Invariants of the render on random terrains and random cameras (hypothesis).

Each example writes a small synthetic DEM, Gaussian hills and ridges on a
tilted plane sampled at 201 x 201 nodes 30 m apart (a 6 km square), as a
GeoTIFF in a projected CRS, and renders it with a random camera: azimuth 0-360
degrees, focal length 20-200 mm on 36 mm film, image 61-301 px wide, eye
1-100 m above the ground, observer within 2 km of the DEM's centre. The reach,
6 km, runs past the DEM's edges, so the sky beyond them is in the tests too.

Three kinds of tolerance appear below:

* exact symmetries of the arithmetic (turning the grid by quarter turns,
  mirroring it) and changes that only round differently (a shift of every
  coordinate by up to 1e7 m) are held to: skylines within 0.05 px; classes and
  views equal except within 2 px of a class boundary; distances within 1e-6
  relative, or, where a height read is ill-conditioned, not past the distance
  of the neighbouring rows (the symmetries hold bit for bit); a stricter test
  holds every distance under translation to 1e-6, now that the core reads
  heights in double precision;
* different discretisations of one terrain (a geographic DEM and its UTM warp)
  differ by what the resampling changed, which is measured and added;
* monotony (distance up a column, skyline elevation against eye height) and
  the plane's horizon formula are checked to 0 or 0.01 px;
* the march's shortcuts (early exit, skipped hidden stretches) change nothing,
  bit for bit.
"""
import dataclasses
import math
import threading
from dataclasses import dataclass

import numpy as np
import pyproj
import pytest
from hypothesis import assume, example, given, note, settings
from hypothesis import strategies as st
from osgeo import gdal

import perspective_relief as pr
from tests.core.test_plane import expected_horizon
from tests.core.test_shortcuts import assert_same_images
from tests.rasters import write_geotiff

gdal.UseExceptions()

CELL = 30.0
N = 201                 # nodes a side
HALF = N * CELL / 2     # 3015 m from the centre to an edge
BASE = 300.0            # height of the base plane at the DEM's centre, metres
MAX_DISTANCE = 6000.0
SKYLINE_TOLERANCE = 0.05  # px

# Fast examples: each renders in about 0.05-0.1 s; the database is off so that
# no .hypothesis folder is left in the repository.
FAST = settings(max_examples=12, deadline=None, database=None)


def floats(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


@dataclass(frozen=True)
class Terrain:
    """Heights as a function of (x, y) metres from the DEM's centre."""

    slope: tuple   # (east, north) rise of the base plane, metres per metre
    hills: tuple   # (x, y, sigma, amplitude), metres: Gaussian bumps (or hollows)
    ridges: tuple  # (x, y, length sigma, width sigma, amplitude, bearing in degrees)

    def heights(self, x, y):
        z = BASE + self.slope[0] * x + self.slope[1] * y
        for cx, cy, sigma, amplitude in self.hills:
            z = z + amplitude * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * sigma * sigma))
        for cx, cy, length, width, amplitude, bearing in self.ridges:
            t = math.radians(bearing)
            u = (x - cx) * math.sin(t) + (y - cy) * math.cos(t)
            v = (x - cx) * math.cos(t) - (y - cy) * math.sin(t)
            z = z + amplitude * np.exp(-u * u / (2 * length * length) - v * v / (2 * width * width))
        return z


def terrains(narrowest=100.0):
    """Terrains whose hills are at least `narrowest` metres wide (sigma), ridges 0.6 of that."""
    hill = st.tuples(floats(-3000, 3000), floats(-3000, 3000), floats(narrowest, narrowest + 800), floats(-150, 400))
    ridge = st.tuples(floats(-3000, 3000), floats(-3000, 3000), floats(500, 3000),
                      floats(0.6 * narrowest, 0.6 * narrowest + 240), floats(50, 300), floats(0, 180))
    return st.builds(Terrain, st.tuples(floats(-0.05, 0.05), floats(-0.05, 0.05)),
                     st.lists(hill, min_size=1, max_size=5).map(tuple), st.lists(ridge, max_size=2).map(tuple))


CAMERAS = st.fixed_dictionaries({
    "azimuth": st.floats(0.0, 360.0, exclude_max=True),
    "focal_length": floats(20.0, 200.0),
    "image_width": st.integers(61, 301),
    "observer_height": floats(1.0, 100.0),
})
OFFSETS = st.tuples(floats(-2000, 2000), floats(-2000, 2000))  # observer from the DEM's centre, metres


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("invariants")


def node_grid(x0, y0, rows=N, cols=N, cell=CELL):
    """Node coordinates (x, y) of a north-up grid with top-left corner (x0, y0), and its geotransform."""
    x = x0 + (np.arange(cols) + 0.5) * cell
    y = y0 - (np.arange(rows) + 0.5) * cell
    xx, yy = np.meshgrid(x, y)
    return xx, yy, (x0, cell, 0.0, y0, 0.0, -cell)


def aeqd(latitude, longitude=24.0):
    """An azimuthal equidistant CRS centred at (latitude, longitude): a local CRS in metres."""
    return f"+proj=aeqd +lat_0={latitude!r} +lon_0={longitude!r} +datum=WGS84 +units=m +no_defs"


def render(path, observer, camera, **kwargs):
    kwargs.setdefault("max_distance", MAX_DISTANCE)
    return pr.render(str(path), observer, **camera, **kwargs)


def shifted(array, dr, dc):
    """`array` moved by (dr, dc) pixels, its edge values repeated into the space left."""
    rows, cols = array.shape
    k = max(abs(dr), abs(dc))
    padded = np.pad(array, k, mode="edge")
    return padded[k - dr:k - dr + rows, k - dc:k - dc + cols]


def near_class_boundary(classes, k=2):
    """Pixels with a pixel of another class within k pixels (any direction)."""
    near = np.zeros(classes.shape, bool)
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            near |= shifted(classes, dr, dc) != classes
    return near


def row_step(distance):
    """Per pixel, the larger distance change to the pixel above or below it (0 where neither is ground)."""
    d = distance.astype(np.float64)
    up = np.abs(d - shifted(d, 1, 0))
    down = np.abs(d - shifted(d, -1, 0))
    return np.fmax(np.nan_to_num(up, nan=0.0), np.nan_to_num(down, nan=0.0))


def assert_same_view(a, b):
    """The tolerances of a view that an exact symmetry or a rounding change should leave alone.

    Skylines within 0.05 px; sky, ground and gaps in the same pixels; classes and
    view values equal except within 2 px of a class boundary; each distance
    within 1e-6 of itself or, at most (a float32 height read can move where a
    line of sight meets its terrain segment), not past the distance of the pixel
    above or below it.
    """
    np.testing.assert_allclose(b.skyline, a.skyline, rtol=0, atol=SKYLINE_TOLERANCE)
    np.testing.assert_array_equal(np.isnan(b.distance), np.isnan(a.distance))
    np.testing.assert_array_equal(b.classes == pr.api.GAP_CLASS, a.classes == pr.api.GAP_CLASS)
    near = near_class_boundary(a.classes) | near_class_boundary(b.classes)
    assert not np.any((a.classes != b.classes) & ~near)
    assert not np.any((a.view != b.view) & ~near)
    ground = np.isfinite(a.distance)
    error = np.abs(b.distance[ground].astype(np.float64) - a.distance[ground])
    bound = np.fmax(1e-6 * a.distance[ground], row_step(a.distance)[ground])
    assert np.all(error <= bound)


def tmerc(false_easting, false_northing):
    return (f"+proj=tmerc +lat_0=35 +lon_0=24 +k=0.9996 +x_0={false_easting:.17g} +y_0={false_northing:.17g} "
            "+ellps=WGS84 +units=m +no_defs")


SHIFTS = st.tuples(floats(-1e7, 1e7), floats(-1e7, 1e7))


# Found by search: the float32 rounding of the height reads moves one distance
# by 7.8e-6 of itself (1.0e-7 once the core reads heights in double precision).
ILL_CONDITIONED = example(
    terrain=Terrain(slope=(-0.023165788672461208, 0.028942240368119557),
                    hills=((-1117.1143666654102, -2272.817406830236, 358.8732172913021, 362.16652595659855),),
                    ridges=((1738.0038795947448, -2939.8852562380994, 997.3330429661879, 130.3472864246967,
                             285.8539279075129, 72.61866994522967),
                            (-1909.1034205915842, 2162.3274740670713, 2767.6753671884057, 132.41951410456213,
                             138.79952605974546, 135.63942770986066))),
    camera={"azimuth": 162.30236196449522, "focal_length": 136.472116176717, "image_width": 291,
            "observer_height": 3.9024437315298477},
    offset=(-620.3470297554463, 1081.508952219101), shift=(2024138.0687035695, -7773828.515025147))


def translated_pair(folder, terrain, offset, camera, shift):
    """Renders of one terrain in a transverse Mercator CRS, and with its false easting and northing
    moved by `shift` so that every coordinate, the observer's too, is near 1e7 m."""
    xx, yy, geotransform = node_grid(-HALF, HALF)
    z = terrain.heights(xx, yy).astype(np.float32)
    near = write_geotiff(folder / "near.tif", z, geotransform, tmerc(0.0, 0.0))
    moved = (geotransform[0] + shift[0],) + geotransform[1:3] + (geotransform[3] + shift[1],) + geotransform[4:]
    far = write_geotiff(folder / "far.tif", z, moved, tmerc(*shift))
    a = render(near, offset, camera)
    b = render(far, (offset[0] + shift[0], offset[1] + shift[1]), camera)
    assume(np.isfinite(a.distance).any())
    return a, b


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, shift=SHIFTS)
@ILL_CONDITIONED
def test_translation_by_1e7_metres_changes_the_view_only_by_rounding(folder, terrain, camera, offset, shift):
    a, b = translated_pair(folder, terrain, offset, camera, shift)
    assert_same_view(a, b)


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, shift=SHIFTS)
@ILL_CONDITIONED
def test_translation_by_1e7_metres_changes_no_distance_beyond_float32_rounding(folder, terrain, camera, offset,
                                                                               shift):
    """Stricter: every distance within 1e-6 of itself. The float32 output allows this: two roundings
    of one double to float32 differ by 2^-23 = 1.2e-7 relative at most."""
    a, b = translated_pair(folder, terrain, offset, camera, shift)
    ground = np.isfinite(a.distance)
    error = np.abs(b.distance[ground].astype(np.float64) - a.distance[ground]) / a.distance[ground]
    assert np.max(error) <= 1e-6


# The symmetries below are exact in the core's arithmetic only without levels of
# detail: the pyramid's 2 x 2 blocks start at the corner of the window read, so a
# turned or mirrored grid is averaged in other blocks (an approximation of the
# same size as the level of detail's own; up to 0.075 px was found, see the report).
NO_LEVELS = {"lod": False}


def rotated_grid(z, geotransform, turns):
    """`z` turned by `turns` quarter turns counterclockwise about the CRS origin, and its geotransform."""
    x0, cell, _, y0, _, _ = geotransform
    rows, cols = z.shape
    corners = np.array([[x0, y0], [x0 + cols * cell, y0 - rows * cell]])
    for _ in range(turns):
        corners = np.column_stack([-corners[:, 1], corners[:, 0]])  # (x, y) -> (-y, x)
    return (np.ascontiguousarray(np.rot90(z, turns)),
            (float(corners[:, 0].min()), cell, 0.0, float(corners[:, 1].max()), 0.0, -cell))


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, turns=st.integers(1, 3), latitude=floats(-70.0, 70.0))
def test_turning_the_terrain_by_quarter_turns_and_the_camera_with_it_changes_nothing(folder, terrain, camera, offset,
                                                                                      turns, latitude):
    """The DEM is in the observer's own azimuthal equidistant CRS, where a quarter turn about the
    observer is an exact isometry that turns every azimuth by 90 degrees: np.rot90 turns the terrain
    counterclockwise, so the camera turns back by as much."""
    crs = aeqd(latitude)
    xx, yy, geotransform = node_grid(-HALF - offset[0], HALF - offset[1])  # the observer at (0, 0)
    z = terrain.heights(xx + offset[0], yy + offset[1]).astype(np.float32)
    a = render(write_geotiff(folder / "upright.tif", z, geotransform, crs), (0.0, 0.0), camera,
               sampling=NO_LEVELS)
    assume(np.isfinite(a.distance).any())
    turned, turned_geotransform = rotated_grid(z, geotransform, turns)
    b = render(write_geotiff(folder / "turned.tif", turned, turned_geotransform, crs), (0.0, 0.0),
               dict(camera, azimuth=(camera["azimuth"] - 90.0 * turns) % 360.0), sampling=NO_LEVELS)
    assert_same_view(a, b)


def mirror_layout(axis, along):
    """Top-left corner of a square DEM symmetric about the line through the CRS origin at
    azimuth `axis` (a multiple of 45), its centre `along` metres off the origin on that line,
    and the array operation that mirrors the DEM about the line."""
    if axis % 180 == 0:      # the line x = 0
        return -HALF, HALF - along, lambda z: z[:, ::-1]
    if axis % 180 == 90:     # y = 0
        return -HALF - along, HALF, lambda z: z[::-1, :]
    if axis % 180 == 45:     # y = x: (x, y) -> (y, x)
        return -HALF - along, HALF - along, lambda z: z[::-1, ::-1].T
    return -HALF - along, HALF + along, lambda z: z.T  # y = -x: (x, y) -> (-y, -x)


@FAST
@given(terrain=terrains(), camera=CAMERAS, axis=st.sampled_from(range(0, 360, 45)), along=floats(-2000, 2000))
def test_a_terrain_symmetric_about_the_view_axis_renders_as_a_mirrored_image(folder, terrain, camera, axis, along):
    """Grid axes and diagonals are the lines about which the grid itself is symmetric. The light
    of the computed hillshade comes along the axis, so the shading is symmetric too."""
    x0, y0, mirror = mirror_layout(axis, along)
    xx, yy, geotransform = node_grid(x0, y0)
    z = terrain.heights(xx - (x0 + HALF), yy - (y0 - HALF))
    z = (0.5 * (z + mirror(z))).astype(np.float32)
    assert np.array_equal(z, mirror(z))
    path = write_geotiff(folder / "symmetric.tif", z, geotransform, aeqd(35.3))
    result = render(path, (0.0, 0.0), dict(camera, azimuth=float(axis)), light_azimuth=float(axis),
                    sampling=NO_LEVELS)
    assume(np.isfinite(result.distance).any())
    flipped = dataclasses.replace(result, skyline=result.skyline[::-1], distance=result.distance[:, ::-1],
                                  classes=result.classes[:, ::-1], view=result.view[:, ::-1])
    assert_same_view(result, flipped)


LATITUDE, LONGITUDE = 35.3, 24.0
ARC_SECOND = 1.0 / 3600.0
EARTH = 6371008.8
TO_UTM = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32635", always_xy=True)
FROM_UTM = pyproj.Transformer.from_crs("EPSG:32635", "EPSG:4326", always_xy=True)
FRAMES_REACH = 1800.0  # stays 200 m inside both DEMs from any observer drawn


def bilinear(z, geotransform, x, y):
    """Bilinear interpolation of node values `z` (nodes at GDAL pixel centres, north-up) at CRS
    points (x, y); NaN outside the nodes' hull."""
    col = (np.asarray(x) - geotransform[0]) / geotransform[1] - 0.5
    row = (np.asarray(y) - geotransform[3]) / geotransform[5] - 0.5
    inside = (col >= 0) & (row >= 0) & (col <= z.shape[1] - 1) & (row <= z.shape[0] - 1)
    j = np.clip(np.floor(col).astype(int), 0, z.shape[1] - 2)
    i = np.clip(np.floor(row).astype(int), 0, z.shape[0] - 2)
    a, b = col - j, row - i
    value = ((1 - a) * (1 - b) * z[i, j] + a * (1 - b) * z[i, j + 1] + (1 - a) * b * z[i + 1, j]
             + a * b * z[i + 1, j + 1])
    return np.where(inside, value, np.nan)


@settings(max_examples=8, deadline=None, database=None)
@given(terrain=terrains(narrowest=300.0), camera=CAMERAS,
       offset=st.tuples(floats(-0.01, 0.01), floats(-0.01, 0.01)))
# A ground height of 690.6275 m: the two DEMs' heights round to 690.627 and 690.628 in the metadata.
@example(terrain=Terrain((0.0, 0.0), ((0.0, 1214.0, 300.0, -2.002552495727287), (0.0, 0.0, 1099.8745098039215, -1.0),
                                      (1.0, 0.0, 1099.0, 399.99999999999994)), ()),
         camera={"azimuth": 0.0, "focal_length": 20.0, "image_width": 61, "observer_height": 1.0},
         offset=(0.0024999999768082395, 0.0))
def test_a_geographic_dem_and_its_utm_warp_show_one_skyline(folder, terrain, camera, offset):
    """The terrain on a 1 arc-second EPSG:4326 grid, and warped by GDAL (bilinear, exact
    transformation) onto a 30 m UTM grid with a node under the observer, so both DEMs put the
    observer at one ground height. The skylines agree within 0.5 px, plus, column by column, what
    the resampling itself can move them: f / (p cos theta) * delta / d for the largest height
    change delta between the two DEMs' surfaces within the reach, d the distance of the nearer
    top ground pixel (never farther than the skyline's crest)."""
    dlon = ARC_SECOND / math.cos(math.radians(LATITUDE))
    steps = np.arange(N) + 0.5 - N / 2
    lon, lat = np.meshgrid(LONGITUDE + steps * dlon, LATITUDE - steps * ARC_SECOND)
    x = np.radians(lon - LONGITUDE) * EARTH * math.cos(math.radians(LATITUDE))
    y = np.radians(lat - LATITUDE) * EARTH
    z = terrain.heights(x, y).astype(np.float32)
    geographic_gt = (LONGITUDE - N / 2 * dlon, dlon, 0.0, LATITUDE + N / 2 * ARC_SECOND, 0.0, -ARC_SECOND)
    geographic = write_geotiff(folder / "geographic.tif", z, geographic_gt, 4326)
    observer = (LONGITUDE + offset[0], LATITUDE + offset[1])
    east, north = TO_UTM.transform(*observer)
    k = 110  # nodes each side of the observer: the warp covers the geographic DEM
    utm = folder / "utm.tif"
    gdal.Warp(str(utm), str(geographic), dstSRS="EPSG:32635", xRes=CELL, yRes=CELL, resampleAlg="bilinear",
              outputBounds=(east - (k + 0.5) * CELL, north - (k + 0.5) * CELL,
                            east + (k + 0.5) * CELL, north + (k + 0.5) * CELL),
              errorThreshold=0, dstNodata=float("nan"))
    a = render(geographic, observer, camera, max_distance=FRAMES_REACH)
    b = render(utm, observer, camera, max_distance=FRAMES_REACH, observer_crs="EPSG:4326")
    assume(np.isfinite(a.distance).any())
    # The warp stores the height it interpolates under the observer as float32, which moves it by up to
    # half a float32 step, and the metadata rounds both heights to the millimetre: they may differ by
    # one in the last digit, never by more.
    ground_a, ground_b = (float(r.metadata["OBSERVER_GROUND_HEIGHT"]) for r in (a, b))
    assert abs(ground_a - ground_b) <= 1e-3 + float(np.spacing(np.float32(ground_a))), (ground_a, ground_b)

    # The largest height change between the two surfaces within the reach, probed at quarter cells.
    dataset = gdal.Open(str(utm))
    warped, utm_gt = dataset.GetRasterBand(1).ReadAsArray().astype(np.float64), dataset.GetGeoTransform()
    dataset = None
    quarter = np.arange(-k, k + 1, 0.25) * CELL
    qe, qn = np.meshgrid(east + quarter, north + quarter)
    inside = np.hypot(qe - east, qn - north) <= FRAMES_REACH + CELL
    qlon, qlat = FROM_UTM.transform(qe[inside], qn[inside])
    delta = np.nanmax(np.abs(bilinear(warped, utm_gt, qe[inside], qn[inside])
                             - bilinear(z.astype(np.float64), geographic_gt, qlon, qlat)))
    note(f"largest height change of the warp within the reach: {delta:.3f} m")

    camera_ = a.camera
    film_x = (np.arange(camera_.image_width) + 0.5 - camera_.image_width / 2) * camera_.pixel_mm
    scale = np.hypot(camera_.focal_length, film_x) / camera_.pixel_mm  # f / (p cos theta)
    tops = [top_distance(r) for r in (a, b)]
    nearest = np.fmin(*tops)
    resampling = np.where(np.isfinite(nearest), scale * delta / np.where(np.isfinite(nearest), nearest, 1.0), 0.0)
    difference = np.abs(a.skyline - b.skyline)
    settled = resampling <= 0.05
    note(f"largest skyline difference {difference.max():.3f} px; "
         f"{difference[settled].max() if settled.any() else 0.0:.3f} px over the {np.sum(settled)} of "
         f"{difference.size} columns where the resampling can move it by 0.05 px at most")
    assert np.all(difference <= 0.5 + resampling)


def top_distance(result):
    """Distance of each column's top ground pixel, NaN where the column shows no ground."""
    ground = np.isfinite(result.distance)
    top = np.argmax(ground, axis=0)
    distance = result.distance[top, np.arange(ground.shape[1])].astype(np.float64)
    return np.where(ground.any(axis=0), distance, np.nan)


UTM = 32635
UTM_ORIGIN = (500000.0, 3900000.0)  # the DEM's centre, Crete


def utm_dem(folder, name, terrain, holes=()):
    """The terrain as a UTM zone 35N DEM centred on UTM_ORIGIN, with NaN (nodata) blocks."""
    xx, yy, geotransform = node_grid(UTM_ORIGIN[0] - HALF, UTM_ORIGIN[1] + HALF)
    z = terrain.heights(xx - UTM_ORIGIN[0], yy - UTM_ORIGIN[1]).astype(np.float32)
    for row, col, height, width in holes:
        z[row:row + height, col:col + width] = np.nan
    return write_geotiff(folder / name, z, geotransform, UTM)


def utm_observer(offset):
    return UTM_ORIGIN[0] + offset[0], UTM_ORIGIN[1] + offset[1]


def render_unless_observer_on_nodata(path, observer, camera, **kwargs):
    try:
        return render(path, observer, camera, **kwargs)
    except pr.api.ParameterError as error:
        assume(error.parameter != "OBSERVER")  # the observer fell into a hole: no view to test
        raise


HOLES = st.lists(st.tuples(st.integers(0, N - 1), st.integers(0, N - 1), st.integers(1, 30), st.integers(1, 30)),
                 max_size=3)


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, holes=HOLES)
def test_up_a_column_distance_never_falls_sky_stays_on_top_and_classes_follow_distance(folder, terrain, camera, offset, holes):
    result = render_unless_observer_on_nodata(utm_dem(folder, "holed.tif", terrain, holes), utm_observer(offset),
                                              camera)
    assume(np.isfinite(result.distance).any())
    gap = result.classes == pr.api.GAP_CLASS
    sky = result.classes == 0
    # Gaps are flagged in every output, and ground is every pixel neither sky nor gap.
    np.testing.assert_array_equal(result.mask == 0, gap)
    np.testing.assert_array_equal(np.isfinite(result.distance), ~sky & ~gap)
    # Sky is a run at the top of each column: a sky pixel has sky above it.
    assert np.all(sky[:-1] >= sky[1:])
    # Going up a column, over ground pixels only (gaps skipped), the distance never falls.
    for column in result.distance.T:
        upward = column[::-1][np.isfinite(column[::-1])]
        assert np.all(np.diff(upward) >= 0)
    # Each ground pixel's class is that of its distance among the 15 breaks, but where storing the
    # distance as float32 may have carried it across a break.
    ground = ~sky & ~gap
    distance = result.distance[ground]
    expected = np.searchsorted(np.asarray(result.breaks), distance.astype(np.float64), side="right") + 1
    breaks = np.asarray(result.breaks)
    nearest_break = np.min(np.abs(distance[:, None].astype(np.float64) - breaks[None, :]), axis=1)
    borderline = nearest_break <= np.spacing(distance)
    assert np.all((result.classes[ground] == expected) | borderline)


def skyline_elevation(result):
    """Elevation angle (radians) of each column's skyline: tan e = y / sqrt(f^2 + x^2) at the film point."""
    camera = result.camera
    film_x = (np.arange(camera.image_width) + 0.5 - camera.image_width / 2) * camera.pixel_mm
    film_y = (camera.image_height / 2 - result.skyline) * camera.pixel_mm
    return np.arctan2(film_y, np.hypot(camera.focal_length, film_x))


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, rise=floats(0.01, 50.0), holes=HOLES)
def test_raising_the_observer_never_raises_the_skyline(folder, terrain, camera, offset, rise, holes):
    """Every terrain point's elevation, (z - eye - drop) / d, falls as the eye rises, so their
    highest, the skyline's, cannot rise. Compared where the higher observer's skyline lies inside
    the image (terrain, not clamped to the top or bottom), to 0.01 px of angle for sampling."""
    path = utm_dem(folder, "raise.tif", terrain, holes)
    low = render_unless_observer_on_nodata(path, utm_observer(offset), camera)
    high = render(path, utm_observer(offset), dict(camera, observer_height=camera["observer_height"] + rise))
    height = high.camera.image_height
    inside = (high.skyline > 0) & (high.skyline < height)
    assume(inside.any())
    pixel_angle = high.camera.pixel_mm / high.camera.focal_length
    rise_in_pixels = (skyline_elevation(high) - skyline_elevation(low))[inside] / pixel_angle
    note(f"largest rise of the skyline: {rise_in_pixels.max():.3g} px")
    assert np.all(rise_in_pixels <= 0.01)


@FAST
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, holes=HOLES)
def test_early_exit_and_skipping_hidden_stretches_change_no_pixel(folder, terrain, camera, offset, holes):
    """The shortcuts drop only samples that could neither fill a row nor move the skyline, so the images
    are the same bit for bit as with early exit off (which renders every sample to the reach)."""
    path = utm_dem(folder, "shortcut.tif", terrain, holes)
    fast = render_unless_observer_on_nodata(path, utm_observer(offset), camera)
    full = render(path, utm_observer(offset), camera, sampling={"early_exit": False})
    note(f"samples: {fast.samples:.0f} with early exit, {full.samples:.0f} without")
    assert_same_images(fast, full)


PLANE_CELL = 600.0  # 200 x 200 cells: a 120 km square, so that no horizon reaches its edges


@pytest.fixture(scope="module")
def plane(tmp_path_factory):
    heights = np.full((200, 200), 812.0, dtype=np.float32)
    geotransform = (UTM_ORIGIN[0] - 100 * PLANE_CELL, PLANE_CELL, 0.0, UTM_ORIGIN[1] + 100 * PLANE_CELL, 0.0,
                    -PLANE_CELL)
    return write_geotiff(tmp_path_factory.mktemp("plane") / "plane.tif", heights, geotransform, UTM)


@FAST
@given(camera=CAMERAS, refraction=floats(-0.3, 0.7), curvature=st.booleans(), reach=floats(1000.0, 50000.0),
       offset=st.tuples(floats(-5000, 5000), floats(-5000, 5000)))
def test_a_plane_horizon_follows_the_curvature_and_refraction_formula(plane, camera, refraction, curvature, reach,
                                                                      offset):
    """tests/core/test_plane.py's formula, for random heights, refraction and reach, to its 0.01 px."""
    result = render(plane, utm_observer(offset), camera, refraction=refraction, curvature=curvature,
                    max_distance=reach)
    expected = expected_horizon(result, camera["observer_height"], reach, refraction, curvature=curvature)
    np.testing.assert_allclose(result.skyline, np.clip(expected, 0, result.camera.image_height), rtol=0, atol=0.01)


def assert_identical(a, b):
    """Every output bit for bit (NaN payloads too), and the sample count."""
    for name in ("view", "distance", "classes", "mask", "skyline"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), name
    assert a.samples == b.samples


def in_parallel(count, function):
    """`function()` in `count` Python threads released together; their results."""
    results = [None] * count
    errors = []
    barrier = threading.Barrier(count)

    def work(k):
        try:
            barrier.wait()
            results[k] = function()
        except BaseException as error:  # reported in the test's thread
            errors.append(error)

    workers = [threading.Thread(target=work, args=(k,)) for k in range(count)]
    for worker in workers:
        worker.start()
    for worker in workers:
        worker.join()
    if errors:
        raise errors[0]
    return results


@settings(max_examples=6, deadline=None, database=None)
@given(terrain=terrains(), camera=CAMERAS, offset=OFFSETS, holes=HOLES)
def test_renders_are_bit_identical_run_to_run_on_any_number_of_threads(folder, terrain, camera, offset, holes):
    path = utm_dem(folder, "repeat.tif", terrain, holes)
    first = render_unless_observer_on_nodata(path, utm_observer(offset), camera, threads=0)
    assert_identical(first, render(path, utm_observer(offset), camera, threads=0))
    assert_identical(first, render(path, utm_observer(offset), camera, threads=1))
    assert_identical(first, render(path, utm_observer(offset), camera, threads=3))
    for result in in_parallel(2, lambda: render(path, utm_observer(offset), camera)):
        assert_identical(first, result)


def test_two_long_renders_in_parallel_python_threads_match_a_lone_render(folder):
    """Renders long enough in the core (exhaustive sampling, which releases the GIL) for the two
    threads to be inside it at once, which their progress reports show: each reports a fraction
    strictly between 0 and 1 between two such reports of the other."""
    terrain = Terrain((0.01, 0.02), ((800.0, 1200.0, 500.0, 350.0), (-900.0, 2000.0, 300.0, 200.0)),
                      ((0.0, 2500.0, 2000.0, 200.0, 150.0, 80.0),))
    path = str(utm_dem(folder, "long.tif", terrain))
    kwargs = dict(azimuth=10.0, image_width=301, observer_height=20.0, max_distance=4000.0,
                  sampling=pr.api.REFERENCE_SAMPLING)
    alone = pr.render(path, utm_observer((0.0, -1500.0)), **kwargs)
    reports, lock = [], threading.Lock()
    names = iter(range(2))

    def render_reporting():
        with lock:
            name = next(names)

        def progress(fraction):
            if 0.0 < fraction < 1.0:
                with lock:
                    reports.append(name)
            return True

        return pr.render(path, utm_observer((0.0, -1500.0)), progress=progress, **kwargs)

    for result in in_parallel(2, render_reporting):
        assert_identical(alone, result)
    first = {name: reports.index(name) for name in (0, 1)}
    last = {name: len(reports) - 1 - reports[::-1].index(name) for name in (0, 1)}
    assert first[0] < last[1] and first[1] < last[0], "the two renders were never in the core at once"
