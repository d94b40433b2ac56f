"""The march's shortcuts skip work, never image content.

With early exit on (the default) a column stops once no terrain ahead can show
in it, and skips the stretches of it where no terrain can rise above what is
already drawn, both bounded by max levels of the DEM. Either only drops
samples that could change nothing, so the images must be the same, bit for
bit, as with early exit off, while far fewer samples are read.
"""
import numpy as np
import pytest

import perspective_relief as pr
from perspective_relief import sample_data
from tests.rasters import write_geotiff

UTM = 32635
CELL = 30.0
N = 401
ORIGIN = (500000.0, 3900000.0)


def assert_same_images(a, b):
    np.testing.assert_array_equal(a.view, b.view)
    np.testing.assert_array_equal(a.classes, b.classes)
    np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(a.distance, b.distance)  # NaN (sky, gaps) equal to NaN
    np.testing.assert_array_equal(a.skyline, b.skyline)


@pytest.fixture(scope="module")
def ridges(tmp_path_factory):
    """Parallel ridges 300 m high and 1.5 km apart, running east-west, with a nodata block behind one."""
    rows = np.arange(N)[:, None]
    cols = np.arange(N)[None, :]
    y = (N - rows) * CELL
    z = 200.0 + 150.0 * (1.0 - np.cos(2 * np.pi * y / 1500.0)) + 0.02 * cols * CELL
    z = z.astype(np.float32)
    z[60:80, 180:220] = np.nan
    geotransform = (ORIGIN[0], CELL, 0.0, ORIGIN[1] + N * CELL, 0.0, -CELL)
    return str(write_geotiff(tmp_path_factory.mktemp("shortcuts") / "ridges.tif", z, geotransform, UTM))


# (azimuth, the largest fraction of the samples the shortcuts may keep). Across the ridges most of what lies
# ahead hides behind the next one (about 0.3 of the samples are kept at 240 px, 0.5-0.6 at 1000 px, where
# the steps are finer than the bounds' blocks); along the trough the valley floor stays in view (0.7-0.8).
VIEWS = [(0.0, 0.65), (20.0, 0.65), (160.0, 0.7), (275.0, 0.9)]


@pytest.mark.parametrize("azimuth, kept", VIEWS)
# At 1000 and 3000 px neighbouring columns share their early-exit bound (groups of 4 and 14 columns,
# whose azimuths span a cell at the reach); at 240 px each column has its own.
@pytest.mark.parametrize("width", [240, 1000, 3000])
def test_early_exit_and_skipped_stretches_leave_the_images_unchanged(ridges, azimuth, kept, width):
    # In a trough between two ridges.
    observer = (ORIGIN[0] + 200.5 * CELL, ORIGIN[1] + N * CELL - 199.7 * CELL)
    kwargs = dict(azimuth=azimuth, image_width=width, max_distance=6000.0, observer_height=2.0)
    fast = pr.render(ridges, observer, **kwargs)
    full = pr.render(ridges, observer, sampling={"early_exit": False}, **kwargs)
    assert_same_images(fast, full)
    assert fast.samples < kept * full.samples, (fast.samples, full.samples)


def test_on_the_srtm3_sample_the_shortcuts_change_nothing(tmp_path):
    dem = sample_data.jacksboro_geotiff(tmp_path / "jacksboro.tif")
    observer, target = sample_data.sample_observer()
    kwargs = dict(target=target, image_width=1200, max_distance=15000.0)
    fast = pr.render(str(dem), observer, **kwargs)
    full = pr.render(str(dem), observer, sampling={"early_exit": False}, **kwargs)
    assert_same_images(fast, full)
    # From the valley floor up at the mountain front most of the view is in sight: 0.85 of the samples stay.
    assert fast.samples < 0.9 * full.samples, (fast.samples, full.samples)
