"""Nodata is never read as a height: lines of sight that cross it are flagged as gaps."""
import numpy as np
import pytest

import perspective_relief as pr
from tests.rasters import write_geotiff

UTM = 32635
CELL = 30.0
N = 401
ORIGIN = (500000.0, 3900000.0)


def slope_dem(dtype, nodata):
    """A plain falling gently northward, with a 20 x 20 cell hole 1.2-1.8 km north of the centre."""
    rows = np.arange(N)[:, None]
    z = 400.0 + 0.01 * rows * CELL + np.zeros((N, N))
    hole = np.zeros((N, N), bool)
    centre = N // 2
    hole[centre - 60:centre - 40, centre - 10:centre + 10] = True
    values = z.astype(dtype)
    values[hole] = nodata
    return values, z.astype(dtype), hole


def holed_slope(folder):
    """The Float32 slope with its NaN hole as a GeoTIFF in `folder`, and the observer at its centre."""
    holed, _, _ = slope_dem(np.float32, np.nan)
    geotransform = (ORIGIN[0], CELL, 0.0, ORIGIN[1] + N * CELL, 0.0, -CELL)
    dem = write_geotiff(folder / "hole.tif", holed, geotransform, UTM)
    return dem, (ORIGIN[0] + (N // 2 + 0.5) * CELL, ORIGIN[1] + (N // 2 + 0.5) * CELL)


@pytest.mark.parametrize("dtype, nodata", [(np.int16, -32768), (np.float32, np.nan), (np.float64, -9999.0)])
def test_a_hole_in_front_is_a_flagged_gap_not_a_pit(tmp_path, dtype, nodata):
    holed, whole, hole = slope_dem(dtype, nodata)
    geotransform = (ORIGIN[0], CELL, 0.0, ORIGIN[1] + N * CELL, 0.0, -CELL)
    with_hole = write_geotiff(tmp_path / "hole.tif", holed, geotransform, UTM,
                              nodata=None if np.isnan(nodata) else nodata)
    without = write_geotiff(tmp_path / "whole.tif", whole, geotransform, UTM)
    observer = (ORIGIN[0] + (N // 2 + 0.5) * CELL, ORIGIN[1] + (N // 2 + 0.5) * CELL)
    kwargs = dict(azimuth=0.0, image_width=301, max_distance=5000.0, observer_height=100.0)
    a = pr.render(str(with_hole), observer, **kwargs)
    b = pr.render(str(without), observer, **kwargs)
    gap = a.classes == pr.api.GAP_CLASS
    assert gap.any(), "the hole should hide part of the view"
    # Gaps are flagged in every output, and only there.
    np.testing.assert_array_equal(a.mask == 0, gap)
    assert np.all(np.isnan(a.distance[gap])) and np.all(a.view[gap] == 0)
    # Outside the gaps, and where the hole does not reach, the images agree.
    columns = ~gap.any(axis=0)
    np.testing.assert_array_equal(a.classes[:, columns], b.classes[:, columns])
    np.testing.assert_allclose(a.distance[:, columns], b.distance[:, columns], rtol=1e-6)
    # No pixel claims a distance that lies inside the hole (1.2 to 1.8 km ahead): nodata was never terrain.
    centre_columns = slice(140, 161)
    d = a.distance[:, centre_columns]
    assert not np.any((d > 1230.0) & (d < 1770.0))


def test_gaps_are_written_as_the_views_mask_and_the_classes_nodata(tmp_path):
    dem, observer = holed_slope(tmp_path)
    result = pr.render(str(dem), observer, azimuth=0.0, image_width=201, max_distance=5000.0, observer_height=100.0)
    paths = pr.save(result, view=str(tmp_path / "v.tif"), classes=str(tmp_path / "c.tif"))
    from osgeo import gdal

    view_file = gdal.Open(paths["view"])  # held: a band outlives no dataset in GDAL's Python bindings
    view = view_file.GetRasterBand(1)
    assert view.GetMaskFlags() == gdal.GMF_PER_DATASET
    np.testing.assert_array_equal(view.GetMaskBand().ReadAsArray() == 0, result.mask == 0)
    classes_file = gdal.Open(paths["classes"])
    assert classes_file.GetRasterBand(1).GetNoDataValue() == pr.api.GAP_CLASS


@pytest.mark.parametrize("width, order", [(301, "adjacent"), (320, "adjacent"), (320, "interleaved")])
def test_the_mask_is_the_same_with_or_without_the_classes(tmp_path, width, order):
    # With the classes the core writes the mask from them (0 where they are GAP_CLASS); without, on its own.
    dem, observer = holed_slope(tmp_path)
    kwargs = dict(azimuth=0.0, image_width=width, max_distance=5000.0, observer_height=100.0,
                  sampling={"column_order": order})
    both = pr.render(str(dem), observer, **kwargs)
    view_only = pr.render(str(dem), observer, outputs=("view",), **kwargs)
    assert view_only.classes is None and (both.mask == 0).sum() > 100
    np.testing.assert_array_equal(both.mask, view_only.mask)
    np.testing.assert_array_equal(both.view, view_only.view)
    np.testing.assert_array_equal(both.mask == 0, both.classes == pr.api.GAP_CLASS)


def test_a_view_mostly_in_gaps_is_warned_of_and_their_share_recorded(tmp_path):
    # The hole's 20 x 20 cells leave a few gaps (no warning); a sea of nodata over the northern half,
    # past 1.2 km, beyond a block standing 300 m high in view (nodata could hide as much), fills much of
    # the view with them: a warning that says how to mend the DEM.
    dem, observer = holed_slope(tmp_path)
    few = pr.render(str(dem), observer, azimuth=0.0, image_width=200, max_distance=5000.0)
    share = float(few.metadata["GAP_PIXELS_PERCENT"])
    assert 0.0 < share < 5.0 and not any("of the image is gaps" in w for w in few.warnings)
    # The count exactly (locate takes a render with none as one whose pixels without a distance are sky).
    assert int(few.metadata["GAP_PIXELS"]) == int((few.mask == 0).sum()) > 0
    assert share == pytest.approx(100.0 * int(few.metadata["GAP_PIXELS"]) / few.mask.size, abs=0.005)
    assert pr.render(str(dem), observer, azimuth=180.0, image_width=200, max_distance=5000.0,
                     outputs=("distance",)).metadata.get("GAP_PIXELS") is None  # neither view nor classes
    _, whole, _ = slope_dem(np.float32, np.nan)
    sea = whole.copy()
    sea[: N // 2 - 40, :] = np.nan
    sea[N // 2 - 12:N // 2 - 9, N // 2 + 3:N // 2 + 6] = 700.0  # a mast-like block in view: what nodata may hide
    geotransform = (ORIGIN[0], CELL, 0.0, ORIGIN[1] + N * CELL, 0.0, -CELL)
    many = pr.render(str(write_geotiff(tmp_path / "sea.tif", sea, geotransform, UTM)), observer, azimuth=0.0,
                     image_width=200, max_distance=5000.0)
    share = float(many.metadata["GAP_PIXELS_PERCENT"])
    assert share >= 5.0
    assert any(w.startswith(f"DEM: {share:.1f} % of the image is gaps, unknown terrain") and "gdal_fillnodata.py" in w
               for w in many.warnings), many.warnings
