"""The paper's own study area: SRTM1 of Lefka Ori, Crete (skipped when ../shared is absent)."""
import numpy as np
import pytest

import perspective_relief as pr
from perspective_relief import api

LEFKA_ORI = "crete_lefka_ori_srtm1/lefka_ori_srtm1_35.15-35.50N_23.75-24.30E.tif"
OMALOS = (23.90, 35.33)       # the Omalos plateau, about 1050 m
PACHNES = (24.08, 35.29)      # toward the high peaks of the range


@pytest.fixture(scope="module")
def lefka_ori(shared_dem_dir):
    path = shared_dem_dir / LEFKA_ORI
    if not path.is_file():
        pytest.skip(f"{path} is not there")
    return str(path)


def test_default_sampling_matches_the_exhaustive_reference(lefka_ori):
    kwargs = dict(target=PACHNES, image_width=360)
    default = pr.render(lefka_ori, OMALOS, **kwargs)
    reference = pr.render(lefka_ori, OMALOS, sampling=api.REFERENCE_SAMPLING, **kwargs)
    terrain = (default.skyline < default.camera.image_height) | (reference.skyline < reference.camera.image_height)
    error = default.skyline[terrain] - reference.skyline[terrain]
    # The targets of the benchmark: skyline RMS <= 0.25 px, max <= 1 px.
    assert np.sqrt(np.mean(error ** 2)) <= 0.25
    assert np.max(np.abs(error)) <= 1.0
    ground = (default.classes > 0) | (reference.classes > 0)
    changed = np.mean(default.classes[ground] != reference.classes[ground])
    assert changed <= 0.005
    # The reference reads over 20 times the samples (its run time is benchmarked in bench/).
    assert reference.samples > 20 * default.samples


def test_geographic_srtm1_view_is_sane(lefka_ori):
    result = pr.render(lefka_ori, OMALOS, target=PACHNES, image_width=600)
    assert result.cells_read < result.cells_total / 3  # only the view wedge is read
    ground = result.classes > 0
    assert 0.2 < ground.mean() < 0.9
    assert np.nanmax(result.distance) <= 15000.0 + 1e-3
    assert float(result.metadata["OBSERVER_GROUND_HEIGHT"]) == pytest.approx(1050, abs=150)
    # The high peaks rise above the horizontal: the skyline is above the image centre somewhere.
    assert result.skyline.min() < result.camera.image_height / 2
