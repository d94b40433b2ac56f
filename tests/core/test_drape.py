"""The drape: a synthetic checkerboard (in another CRS than the DEM) lands where the ground
coordinates say, lit by the shade class and faded with distance; sky and uncovered ground keep the palette."""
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
    expected = (1 - fade)[:, None] * np.clip(base * view_map.drape_light(s)[:, None], 0, 255) \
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
