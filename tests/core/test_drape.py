"""The drape: a synthetic checkerboard (in another CRS than the DEM) lands where the ground
coordinates say, lit by the shade class and faded with distance; sky and uncovered ground keep the palette.
Bright colours keep their differences under the light; colours in 16 bits are scaled, and a stretch of
their own values, little ground covered, and a drape not asked for are warned of."""
import numpy as np
import pyproj
import pytest

import perspective_relief as pr
from perspective_relief import view_map
from tests.rasters import write_geotiff

UTM = 32635
CELL = 20.0
ORIGIN = (500000.0, 3960000.0)
SQUARE = 0.004  # degrees: about 360 m north-south and 450 m east-west here
RED, BLUE = (200, 0, 0), (0, 0, 200)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    folder = tmp_path_factory.mktemp("drape")
    rows, cols = np.mgrid[0:601, 0:601]
    hill = 300.0 * np.exp(-(((rows - 200) * CELL) ** 2 + ((cols - 300) * CELL) ** 2) / (2 * 1500.0 ** 2))
    dem = write_geotiff(folder / "dem.tif", (100.0 + hill).astype(np.float32),
                        (ORIGIN[0], CELL, 0.0, ORIGIN[1], 0.0, -CELL), UTM)
    to_lonlat = pyproj.Transformer.from_crs(UTM, 4326, always_xy=True)
    west, north = to_lonlat.transform(ORIGIN[0] - 2000, ORIGIN[1] + 2000)
    east, south = to_lonlat.transform(ORIGIN[0] + 14000, ORIGIN[1] - 14000)
    step = SQUARE / 40  # 40 drape cells a square
    width, height = int((east - west) / step), int((north - south) / step)
    lon = west + (np.arange(width) + 0.5) * step
    lat = north - (np.arange(height) + 0.5) * step
    even = ((np.floor((lon[None, :] - west) / SQUARE) + np.floor((north - lat[:, None]) / SQUARE)) % 2) == 0
    rgb = np.stack([np.where(even, c_even, c_odd) for c_even, c_odd in zip(RED, BLUE)]).astype(np.uint8)
    drape = write_geotiff(folder / "checker.tif", rgb, (west, step, 0.0, north, 0.0, -step), 4326)
    return str(dem), str(drape), (west, north)


def test_checkerboard_squares_land_where_the_ground_is(scene):
    dem, drape, (west, north) = scene
    observer = (ORIGIN[0] + 300 * CELL, ORIGIN[1] - 580 * CELL)
    result = pr.render(dem, observer, azimuth=0.0, observer_height=30.0, image_width=400, drape=drape,
                       outputs=("view", "ground", "draped"))
    draped = result.draped.astype(int)
    assert draped.shape == (result.camera.image_height, 400, 3)
    x, y = result.ground[0], result.ground[1]
    ground = np.isfinite(x)
    lon, lat = pyproj.Transformer.from_crs(UTM, 4326, always_xy=True).transform(x[ground], y[ground])
    u, v = (lon - west) / SQUARE, (north - lat) / SQUARE
    # Away from the squares' edges (a tenth of a square), the colour is the square's.
    clear = (np.abs(u - np.round(u)) > 0.1) & (np.abs(v - np.round(v)) > 0.1)
    even = ((np.floor(u) + np.floor(v)) % 2 == 0)[clear]
    pixels = draped[ground][clear]
    assert clear.sum() > 10000
    assert np.all((pixels[:, 0] > pixels[:, 2]) == even)  # red squares redder, blue squares bluer
    # Lit by the shade class and faded toward the sky's horizon colour by distance class d.
    view = result.view[ground][clear]
    s, d = view // 16, view % 16
    fade = view_map.DRAPE_FADE * d / 15.0
    base = np.where(even[:, None], np.array(RED), np.array(BLUE))
    expected = (1 - fade)[:, None] * view_map.lit_colour(base, view_map.drape_light(s)[:, None]) \
        + fade[:, None] * result.palette[0].astype(float)
    assert np.max(np.abs(pixels - expected)) <= 0.5 + 1e-9
    # The sky keeps the palette's grades.
    sky = result.view < 16
    assert np.array_equal(result.draped[sky], result.palette[result.view[sky]])


def test_drape_without_a_raster_names_drape(scene):
    dem, _, _ = scene
    with pytest.raises(pr.ParameterError, match="DRAPE"):
        pr.render(dem, (ORIGIN[0] + 6000, ORIGIN[1] - 11000), azimuth=0.0, outputs=("draped",))


def test_drape_written_as_rgb(scene, tmp_path):
    from osgeo import gdal

    dem, drape, _ = scene
    result = pr.render(dem, (ORIGIN[0] + 6000, ORIGIN[1] - 11600), azimuth=0.0, image_width=120, drape=drape,
                       outputs=("draped",))
    assert result.view is None and result.ground is None
    path = pr.save(result, draped=str(tmp_path / "draped.tif"))["draped"]
    dataset = gdal.Open(path)
    assert dataset.RasterCount == 3
    assert [dataset.GetRasterBand(i).GetColorInterpretation() for i in (1, 2, 3)] == \
        [gdal.GCI_RedBand, gdal.GCI_GreenBand, gdal.GCI_BlueBand]
    assert np.array_equal(np.moveaxis(dataset.ReadAsArray(), 0, 2), result.draped)


def test_light_multiplies_and_eases_bright_colours_short_of_white():
    # Hand-computed: c f up to f = 1; above, c + (255 - c) (1 - exp(-c (f - 1) / (255 - c))).
    rgb = np.array([0.0, 100.0, 200.0, 255.0])
    assert np.allclose(view_map.lit_colour(rgb, 0.5), [0.0, 50.0, 100.0, 127.5])
    assert np.allclose(view_map.lit_colour(rgb, 1.0), rgb)
    assert np.allclose(view_map.lit_colour(rgb, 1.55),
                       [0.0, 100 + 155 * (1 - np.exp(-55 / 155)), 200 + 55 * (1 - np.exp(-2.0)), 255.0])
    # Every shade class gives another colour, brighter with the class, short of 255 below it.
    light = view_map.drape_light(np.arange(1, 16))
    for c in (30.0, 180.0, 230.0, 250.0):
        out = view_map.lit_colour(np.full(15, c), light)
        assert np.all(np.diff(out) > 0) and out[-1] < 255.0, (c, out)
    # Small gains against the headroom stay near the product: a dark green's 40 at the brightest class
    # gives 60.9 against 62 (within 2 %).
    assert abs(view_map.lit_colour(np.array([40.0]), 1.55)[0] / (40 * 1.55) - 1) < 0.02


# The view of the scaled drapes: from the south edge, 30 m up, looking north over the hill.
VIEW_OBSERVER = (ORIGIN[0] + 300 * CELL, ORIGIN[1] - 580 * CELL)
VIEW = dict(azimuth=0.0, observer_height=30.0, image_width=200, outputs=("draped",))


def _bands(path, planes, data_type, like, alpha=None, nbits=None):
    """A drape of `planes` (3 arrays) on the grid of drape `like`, as `data_type`, with an alpha band and
    declaring NBITS when given."""
    from osgeo import gdal

    source = gdal.Open(like)
    out = gdal.GetDriverByName("GTiff").Create(str(path), source.RasterXSize, source.RasterYSize,
                                               3 + (alpha is not None), data_type,
                                               [f"NBITS={nbits}"] if nbits else [])
    out.SetGeoTransform(source.GetGeoTransform())
    out.SetProjection(source.GetProjection())
    for i, plane in enumerate(planes):
        out.GetRasterBand(i + 1).WriteArray(plane)
    if alpha is not None:
        out.GetRasterBand(4).SetColorInterpretation(gdal.GCI_AlphaBand)
        out.GetRasterBand(4).WriteArray(alpha)
    out = None
    return str(path)


def _checker_copy(drape, path, scale, data_type, nbits=None):
    """The checkerboard drape's bands times `scale`, as `data_type`."""
    from osgeo import gdal

    return _bands(path, gdal.Open(drape).ReadAsArray().astype(float) * scale, data_type, drape, nbits=nbits)


def test_16_bit_colours_are_scaled_by_their_bit_depth_or_stretched_with_a_warning(scene, tmp_path):
    from osgeo import gdal

    dem, drape, _ = scene
    observer, kwargs = VIEW_OBSERVER, VIEW
    plain = pr.render(dem, observer, drape=drape, **kwargs)
    assert "DRAPE_COLOURS" not in plain.metadata and not any("DRAPE" in w for w in plain.warnings)
    # 12-bit colours in UInt16 that say so (NBITS=12): 0 to 4095 taken to 0 to 255, no warning.
    twelve = _checker_copy(drape, tmp_path / "twelve.tif", 4095 / 255, gdal.GDT_UInt16, nbits=12)
    result = pr.render(dem, observer, drape=twelve, **kwargs)
    assert np.max(np.abs(result.draped.astype(int) - plain.draped.astype(int))) <= 1
    assert result.metadata["DRAPE_COLOURS"] == "UInt16 colours 0 to 4095 taken to 0 to 255 (NBITS=12)"
    assert not any("DRAPE" in w for w in result.warnings)
    # Reflectance in Float32, 0 to 1: scaled to 0 to 255.
    reflectance = _checker_copy(drape, tmp_path / "reflectance.tif", 1 / 255, gdal.GDT_Float32)
    result = pr.render(dem, observer, drape=reflectance, **kwargs)
    assert np.max(np.abs(result.draped.astype(int) - plain.draped.astype(int))) <= 1
    # The same 12-bit values that do not say so: stretched over the file's own 2 to 98 % (here 0 to
    # 3212, the squares' 0 and 200 in 12 bits), with a warning saying how and what to give instead.
    bare = _checker_copy(drape, tmp_path / "bare.tif", 4095 / 255, gdal.GDT_UInt16)
    result = pr.render(dem, observer, drape=bare, **kwargs)
    warning = [w for w in result.warnings if w.startswith("DRAPE:")]
    assert len(warning) == 1 and "2 to 98 % of the file's values" in warning[0] and "-ot Byte" in warning[0]
    assert result.metadata["DRAPE_COLOURS"] == "UInt16 colours 0 to 3212 taken to 0 to 255 (2 to 98 % of the " \
                                               "file's values)"
    assert "DRAPE:" in result.metadata["WARNINGS"]
    # The squares keep their colours, their 200 stretched to 255: red squares red, blue ones blue
    # (values over 255 were cut to 255, and both squares came out magenta).
    ground = result.draped[plain.draped[..., 0] != plain.draped[..., 2]].astype(int)
    red = plain.draped[plain.draped[..., 0] != plain.draped[..., 2]][:, 0] > \
        plain.draped[plain.draped[..., 0] != plain.draped[..., 2]][:, 2]
    assert red.any() and (~red).any()
    assert np.all((ground[:, 0] > ground[:, 2]) == red)


def test_a_drape_over_little_of_the_view_is_warned_of(scene, tmp_path):
    from osgeo import gdal

    dem, drape, _ = scene
    observer = (ORIGIN[0] + 300 * CELL, ORIGIN[1] - 580 * CELL)
    # A patch of the checkerboard 1 km square, 6 km in front of the observer.
    small = str(tmp_path / "patch.tif")
    source = gdal.Open(drape)
    g = source.GetGeoTransform()
    lon, lat = pyproj.Transformer.from_crs(UTM, 4326, always_xy=True).transform(observer[0] - 500,
                                                                                 observer[1] + 6500)
    gdal.Translate(small, source, srcWin=[int((lon - g[0]) / g[1]), int((lat - g[3]) / g[5]), 100, 90])
    result = pr.render(dem, observer, azimuth=0.0, observer_height=30.0, image_width=200, drape=small,
                       outputs=("draped",))
    share = float(result.metadata["DRAPE_GROUND_PERCENT"])
    assert 0 < share < 50
    assert any(w.startswith(f"DRAPE: it covers {share:.2f} % of the ground in view") for w in result.warnings)
    full = pr.render(dem, observer, azimuth=0.0, observer_height=30.0, image_width=200, drape=drape,
                     outputs=("draped",))
    assert float(full.metadata["DRAPE_GROUND_PERCENT"]) == 100.0
    assert not any(w.startswith("DRAPE:") for w in full.warnings)


def test_a_drape_given_without_the_draped_view_is_warned_of(scene):
    dem, drape, _ = scene
    result = pr.render(dem, (ORIGIN[0] + 6000, ORIGIN[1] - 11600), azimuth=0.0, image_width=120, drape=drape,
                       outputs=("view",))
    assert result.draped is None
    assert any(w.startswith("DRAPE: a drape is given but the draped view is not asked for") for w in result.warnings)


def test_colour_scales_of_glints_one_value_and_transparency(scene, tmp_path):
    from osgeo import gdal

    dem, drape, _ = scene
    observer, kwargs = VIEW_OBSERVER, VIEW
    plain = pr.render(dem, observer, drape=drape, **kwargs)
    rgb = gdal.Open(drape).ReadAsArray().astype(float)
    # Reflectance with a glint above 1 in one pixel: still reflectance, the glint cut to white.
    reflectance = rgb / 255.0
    reflectance[0, 0, 0] = 1.03
    result = pr.render(dem, observer, drape=_bands(tmp_path / "glint.tif", reflectance, gdal.GDT_Float32, drape),
                       **kwargs)
    assert result.metadata["DRAPE_COLOURS"].endswith("(reflectance 0 to 1)")
    assert np.max(np.abs(result.draped.astype(int) - plain.draped.astype(int))) <= 1
    # One value in every band (UInt16 1000): taken as 0 to 1000, so white, not black, and warned of.
    flat = _bands(tmp_path / "flat.tif", np.full(rgb.shape, 1000.0), gdal.GDT_UInt16, drape)
    result = pr.render(dem, observer, drape=flat, **kwargs)
    assert result.metadata["DRAPE_COLOURS"].startswith("UInt16 colours 0 to 1000 taken")
    ground = plain.draped[..., 0] != plain.draped[..., 2]
    assert result.draped[ground].min() > 100
    # An alpha band: where it is 0 the drape does not cover the ground, which keeps the palette.
    alpha = np.full(rgb.shape[1:], 255, dtype=np.uint8)
    alpha[:, : rgb.shape[2] // 2] = 0
    half = pr.render(dem, observer, drape=_bands(tmp_path / "rgba.tif", rgb, gdal.GDT_Byte, drape, alpha=alpha),
                     **kwargs)
    assert 5.0 < float(half.metadata["DRAPE_GROUND_PERCENT"]) < 95.0


def test_a_drape_on_levels_read_apart_lands_where_the_ground_is(tmp_path):
    """On a DEM read by levels of detail, the drape is resampled over each level the view read, and each
    pixel takes its colour from the grid of the level read at its distance: away from the squares' edges
    (by two of the coarsest level's cells) every ground pixel has its square's colour, near and far, as
    in the same view read in one window."""
    size, cell = 3072, 5.0
    dem = write_geotiff(tmp_path / "plane.tif", np.full((size, size), 100.0, dtype=np.float32),
                        (ORIGIN[0], cell, 0.0, ORIGIN[1], 0.0, -cell), UTM, options=["TILED=YES"])
    square = 400.0  # metres, in the DEM's CRS
    step = 10.0
    n = int(size * cell / step)
    centre = (np.arange(n) + 0.5) * step
    even = ((np.floor(centre[None, :] / square) + np.floor(centre[:, None] / square)) % 2) == 0
    rgb = np.stack([np.where(even, a, b) for a, b in zip(RED, BLUE)]).astype(np.uint8)
    drape = write_geotiff(tmp_path / "checker.tif", rgb, (ORIGIN[0], step, 0.0, ORIGIN[1], 0.0, -step), UTM,
                          options=["TILED=YES"])
    view = dict(observer=(ORIGIN[0] + 800.0, ORIGIN[1] - 15000.0), observer_height=150.0, azimuth=40.0,
                max_distance=15000.0, image_width=600, drape=str(drape), outputs=("view", "distance", "ground", "draped"))
    apart = pr.render(str(dem), **view)
    whole = pr.render(str(dem), read="wedge", **view)
    assert len(apart.read_levels) >= 3 and not whole.read_levels
    coarsest = cell * (1 << apart.read_levels[-1].level)
    for result in (apart, whole):
        x, y = result.ground[0], result.ground[1]
        ground = np.isfinite(x)
        u, v = (x[ground] - ORIGIN[0]) / square, (ORIGIN[1] - y[ground]) / square
        clear = ((np.abs(u - np.round(u)) * square > 2 * coarsest) & (np.abs(v - np.round(v)) * square > 2 * coarsest))
        pixels = result.draped[ground][clear].astype(int)
        assert clear.sum() > 20000
        assert np.all((pixels[:, 0] > pixels[:, 2]) == ((np.floor(u) + np.floor(v)) % 2 == 0)[clear])
        # the far levels' grids serve pixels too: beyond level 2's band's start, clear of the edges
        assert np.count_nonzero(result.distance[ground][clear] > apart.read_levels[2].near) > 200


def test_each_ground_pixel_takes_the_grid_of_the_level_its_distance_reads():
    """view_map.drape over two overlapping grids of other colours: a pixel nearer than the second grid's
    start takes the first's colour, one at its start or beyond the second's (the last start its distance
    reaches, as the core's level_at); the sky keeps the palette."""
    table = np.zeros((256, 3), dtype=np.uint8)
    view = np.full((1, 4), 16 * 8 + 1, dtype=np.uint8)  # ground, shade class 8 (light 1), distance class 1
    view[0, 3] = 5  # sky
    ground = np.zeros((3, 1, 4))
    ground[0] = [[0.5, 1.5, 2.5, np.nan]]
    ground[1] = 0.5
    red = np.zeros((4, 1, 4), dtype=np.uint8)
    red[0], red[3] = 200, 255
    blue = np.zeros((4, 1, 4), dtype=np.uint8)
    blue[2], blue[3] = 200, 255
    geotransform = (0.0, 1.0, 0.0, 1.0, 0.0, -1.0)
    distance = np.array([[99.0, 100.0, 150.0, np.nan]], dtype=np.float32)
    picture, covered = view_map.drape(view, None, ground, [(red, geotransform, 0.0), (blue, geotransform, 100.0)],
                                      table, distance=distance)
    fade = 1.0 - view_map.DRAPE_FADE / 15.0  # distance class 1, toward the horizon colour (black here)
    assert picture[0, 0].tolist() == [round(200 * fade), 0, 0]
    assert picture[0, 1].tolist() == [0, 0, round(200 * fade)] == picture[0, 2].tolist()
    assert picture[0, 3].tolist() == [0, 0, 0] and covered == 1.0
    with pytest.raises(ValueError, match="distance"):
        view_map.drape(view, None, ground, [(red, geotransform, 0.0), (blue, geotransform, 100.0)], table)


def test_read_levels_serves_the_drape(tmp_path):
    """read='levels' takes a drape (its grids follow the levels): DEM_READ lists the levels, and the drape
    colours the ground."""
    dem = write_geotiff(tmp_path / "plane.tif", np.full((3072, 3072), 100.0, dtype=np.float32),
                        (ORIGIN[0], 5.0, 0.0, ORIGIN[1], 0.0, -5.0), UTM, options=["TILED=YES"])
    rgb = np.zeros((3, 64, 64), dtype=np.uint8)
    rgb[0] = 220
    drape = write_geotiff(tmp_path / "red.tif", rgb, (ORIGIN[0], 240.0, 0.0, ORIGIN[1], 0.0, -240.0), UTM)
    result = pr.render(str(dem), (ORIGIN[0] + 800.0, ORIGIN[1] - 15000.0), observer_height=150.0, azimuth=40.0,
                       max_distance=15000.0, image_width=300, read="levels", drape=str(drape),
                       outputs=("view", "draped"))
    assert result.metadata["DEM_READ"].startswith("level 0") and float(result.metadata["DRAPE_GROUND_PERCENT"]) > 99.0
    ground = result.view >= 16
    assert np.all(result.draped[ground][:, 0] > result.draped[ground][:, 2])
