"""The fine-DEM sweep's microrelief (bench/fine.py add_microrelief): seeded value noise of the stated
RMS added to a DEM, none at the observer's feet, nodata kept, with average overviews."""
import numpy as np
import pytest
from osgeo import gdal, osr
from pyproj import Transformer

from bench import fine

EPSG = 32635


def write_dem(path, z, nodata=-32768.0):
    dataset = gdal.GetDriverByName("GTiff").Create(str(path), z.shape[1], z.shape[0], 1, gdal.GDT_Float32,
                                                   ["TILED=YES"])
    dataset.SetGeoTransform((300000.0, 5.0, 0.0, 3900000.0, 0.0, -5.0))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(EPSG)
    dataset.SetProjection(srs.ExportToWkt())
    band = dataset.GetRasterBand(1)
    band.SetNoDataValue(nodata)
    band.WriteArray(z)
    dataset = None
    return str(path)


def read(path):
    dataset = gdal.Open(path)
    band = dataset.GetRasterBand(1)
    return band.ReadAsArray().astype(np.float64), band.GetOverviewCount()


@pytest.mark.parametrize("factor", [1, 2, 4, 8])
def test_the_spline_weights_sum_to_one_and_stay_on_the_lattice(factor):
    first, weights = fine._spline_weights(1000, factor)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    assert (weights >= 0).all()
    assert first.min() >= 0 and first.max() + 3 < 1000 // factor + 4


def test_microrelief_has_its_rms_none_at_the_observer_and_keeps_nodata(tmp_path):
    rows, cols = 1200, 1400  # 7 x 6 km
    y, x = np.mgrid[0:rows, 0:cols]
    z = (500.0 + 0.2 * x + 0.1 * y).astype(np.float32)
    z[1000:1100, 100:300] = -32768.0
    source = write_dem(tmp_path / "plane.tif", z)
    observer_xy = (300000.0 + 5.0 * 700.5, 3900000.0 - 5.0 * 600.5)  # the centre of cell (600, 700)
    observer = Transformer.from_crs(EPSG, 4326, always_xy=True).transform(*observer_xy)
    target = str(tmp_path / "relief.tif")
    fine.add_microrelief(source, target, 2.0, observer)
    relief, overviews = read(target)
    assert overviews == 6
    plain = z.astype(np.float64)
    assert (relief[1000:1100, 100:300] == -32768.0).all()
    distance = np.hypot((x - 700.0) * 5.0, (y - 600.0) * 5.0)
    near = distance < fine.RELIEF_CLEAR[0] - 10.0
    assert (relief[near] == plain[near]).all()
    far = (distance > fine.RELIEF_CLEAR[1] + 10.0) & (plain != -32768.0)
    added = relief[far] - plain[far]
    assert abs(added.mean()) < 0.1
    assert added.std() == pytest.approx(2.0, rel=0.1)
    again = str(tmp_path / "again.tif")
    fine.add_microrelief(source, again, 2.0, observer)
    assert (read(again)[0] == relief).all()  # seeded


def test_building_the_overviews_leaves_gdals_configuration_as_it_was(tmp_path):
    z = np.full((300, 300), 100.0, dtype=np.float32)
    path = write_dem(tmp_path / "flat.tif", z)
    gdal.SetConfigOption("PREDICTOR_OVERVIEW", None)
    fine._build_overviews(path)
    assert read(path)[1] == 6
    for key in ("COMPRESS_OVERVIEW", "PREDICTOR_OVERVIEW", "GDAL_NUM_THREADS"):
        assert gdal.GetConfigOption(key) is None, key
