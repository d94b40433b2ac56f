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
