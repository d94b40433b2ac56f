"""Only the view wedge of the DEM is read, and that changes nothing in the image."""
import numpy as np
import pytest

import perspective_relief as pr
from perspective_relief import sample_data


@pytest.mark.parametrize("azimuth, reach", [(240.0, 15000.0), (10.0, 6000.0), (135.0, 3000.0)])
def test_the_wedge_gives_the_image_of_the_whole_dem(jacksboro_tif, azimuth, reach):
    kwargs = dict(observer_crs="EPSG:4326", azimuth=azimuth, max_distance=reach, image_width=300)
    wedge = pr.render(str(jacksboro_tif), sample_data.OBSERVER_LONLAT, **kwargs)
    whole = pr.render(str(jacksboro_tif), sample_data.OBSERVER_LONLAT, read="whole", **kwargs)
    assert whole.cells_read == whole.cells_total
    assert wedge.cells_read < 0.5 * wedge.cells_total
    np.testing.assert_array_equal(wedge.classes, whole.classes)
    np.testing.assert_array_equal(wedge.view, whole.view)
    # Float32 heights are the same; only the frame lattice's origin differs, to the last bits.
    np.testing.assert_allclose(wedge.skyline, whole.skyline, atol=1e-6)
    np.testing.assert_allclose(wedge.distance, whole.distance, rtol=1e-6)


@pytest.mark.parametrize("azimuth, reach", [(240.0, 15000.0), (10.0, 8000.0)])
def test_a_hillshade_computed_where_read_gives_the_image_of_the_window_s_hillshade(jacksboro_tif, monkeypatch,
                                                                                   azimuth, reach):
    """One window read at one level of detail, of at least a cell a pixel, has its hillshade computed where
    the samples read it instead of over the whole window: the same image, bit for bit, and the same
    samples (the window is then the core's one level over the whole frame, with render's bounds)."""
    from perspective_relief import api
    kwargs = dict(observer_crs="EPSG:4326", azimuth=azimuth, max_distance=reach, image_width=100)
    calls = []
    hillshade = api._core.hillshade
    monkeypatch.setattr(api._core, "hillshade", lambda *a, **k: calls.append(1) or hillshade(*a, **k))
    where_read = pr.render(str(jacksboro_tif), sample_data.OBSERVER_LONLAT, **kwargs)
    assert where_read.levels == 1 and where_read.cells_read >= 100 * where_read.camera.image_height
    assert not calls  # no hillshade of the window
    monkeypatch.setattr(api, "SHADE_WHERE_READ_CELLS", float("inf"))
    held = pr.render(str(jacksboro_tif), sample_data.OBSERVER_LONLAT, **kwargs)
    assert calls == [1]
    for name in ("view", "distance", "classes", "mask", "skyline"):
        np.testing.assert_array_equal(getattr(where_read, name), getattr(held, name), err_msg=name)
    assert where_read.samples == held.samples
