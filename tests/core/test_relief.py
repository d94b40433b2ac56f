"""The relief below the levels' cells (levels.level_relief, window_reliefs, plan_reliefs,
relief_lod_pixels): a level's node is the mean of its block, which lies below the block's peaks, so
where the DEM holds relief finer than a level's cells the render lowers lod_pixels, reading that level
farther out, and DEM_READ says so; a smooth DEM renders as it would without the rule, bit for bit."""
import math

import numpy as np
import pytest

from perspective_relief import api, levels
from tests.rasters import write_geotiff

GEOTRANSFORM = (300000.0, 5.0, 0.0, 3900000.0, 0.0, -5.0)
VIEW = dict(observer=(300800.0, 3885000.0), observer_height=300.0, azimuth=40.0, max_distance=15000.0,
            image_width=600)


def _rms(total_count):
    total, count = total_count
    return math.sqrt(total / count)


def test_a_plane_has_no_relief_below_its_cells():
    y, x = np.mgrid[0:64, 0:96].astype(np.float32)
    plane = (500.0 + 0.7 * x - 0.3 * y).astype(np.float32)
    total, count = levels.level_relief(plane)
    assert count > 0 and math.sqrt(total / count) < 1e-4  # the bilinear surface of a plane's means is the plane


def test_a_checkerboard_has_its_amplitude_as_relief_and_none_a_level_up():
    """Each 2 x 2 block of a checkerboard of +-a on a plane has the plane's mean: every node lies a from the
    means' bilinear surface, so the relief is a; halved once, the checkerboard is gone."""
    y, x = np.mgrid[0:64, 0:96]
    plane = 500.0 + 0.7 * x - 0.3 * y
    board = (plane + 2.5 * np.where((x + y) % 2, 1.0, -1.0)).astype(np.float32)
    assert _rms(levels.level_relief(board)) == pytest.approx(2.5, abs=1e-3)
    first, second = levels.window_reliefs(board, 3)
    assert first == pytest.approx(2.5, abs=1e-3)
    assert second < 1e-3


def test_unread_and_nodata_nodes_count_for_nothing():
    y, x = np.mgrid[0:64, 0:96]
    board = (500.0 + 2.5 * np.where((x + y) % 2, 1.0, -1.0)).astype(np.float32)
    board[:, :30] = -np.inf  # outside the pieces read
    board[20:30, 50:60] = np.nan
    total, count = levels.level_relief(board)
    assert count > 0 and math.sqrt(total / count) == pytest.approx(2.5, abs=1e-3)


def test_lod_pixels_is_lowered_where_a_levels_relief_spans_more_than_a_tenth_of_a_footprint():
    """Reliefs e_1 = 1 m and e_2 = 3 m on 5 m cells: R_1 = 1 m against level 1's 10 m cells, R_2 = sqrt(10) m
    against level 2's 20 m; each level serves from where R_k spans RELIEF_PIXELS footprints at most."""
    lod, bias = levels.relief_lod_pixels([1.0, 3.0], 5.0, 2.0)
    assert lod == pytest.approx(min(2.0, levels.RELIEF_PIXELS * 10.0 / 1.0, levels.RELIEF_PIXELS * 20.0 / math.sqrt(10.0)))
    assert bias == pytest.approx(max(1.0 * 2.0 / 10.0, math.sqrt(10.0) * 2.0 / 20.0))
    assert levels.relief_lod_pixels([0.0, 0.0], 5.0, 1.0) == (1.0, 0.0)
    assert levels.relief_lod_pixels([10.0], 5.0, 2.0)[0] == levels.RELIEF_FLOOR * 2.0  # no lower than the floor


def _dem(path, noise_rms):
    """3071 x 3069 cells of 5 m, rolling hills, with white noise of `noise_rms` metres on every cell."""
    y, x = np.mgrid[0:3069, 0:3071].astype(np.float32)
    z = 400.0 + 60.0 * np.sin(x / 97.0) * np.cos(y / 131.0) + 25.0 * np.sin((x + 2 * y) / 41.0)
    del x, y
    if noise_rms:
        z += np.random.default_rng(7).normal(0.0, noise_rms, z.shape).astype(np.float32)
    return str(write_geotiff(path, z.astype(np.float32), GEOTRANSFORM, 32635, options=["TILED=YES"]))


@pytest.mark.parametrize("lod_pixels", [1.0, 3.0])
def test_a_rough_dem_reads_its_levels_farther_out_down_to_the_floor(tmp_path, lod_pixels):
    """Hills with 4 m of noise on every cell call for lod_pixels 0.28: asked 1, the render lowers it so far
    that one level serves out to the reach, and its skyline is that of the full-resolution render; asked
    3, it lowers it to the floor, a quarter (DEM_READ says so), and its skyline lies nearer that render's
    than without the rule, which lies lower by more than 0.1 px on average."""
    dem = _dem(tmp_path / "rough.tif", 4.0)
    sampling = {"lod_pixels": lod_pixels}
    result = api.render(dem, sampling=sampling, **VIEW)
    described = result.metadata["DEM_READ"]
    lowered = 0.28 if lod_pixels == 1.0 else levels.RELIEF_FLOOR * lod_pixels
    floor = ", the lowest it goes (a quarter of the value asked, 0.1 at least)" if lod_pixels == 3.0 else ""
    assert (f"the far terrain read at finer levels of detail than asked, SAMPLING_LOD_PIXELS (lod_pixels) {lowered:g} "
            f"instead of {lod_pixels:g}{floor}: at {lod_pixels:g} the DEM's relief finer than the levels' cells would "
            "have lowered the far skyline by about ") in described
    exact = api.render(dem, sampling={"lod": False}, **VIEW)
    ground = (result.skyline < result.view.shape[0]) | (exact.skyline < exact.view.shape[0])
    assert ground.mean() > 0.5
    unruled = api.render(dem, sampling={**sampling, "lod_relief": False}, **VIEW)
    assert unruled.relief_note == "" and "relief" not in unruled.metadata["DEM_READ"]
    low, unruled_low = (render.skyline[ground] - exact.skyline[ground] for render in (result, unruled))
    assert np.mean(unruled_low) > 0.1  # lower in the image: larger rows
    if lod_pixels == 1.0:
        assert result.levels == 1 and np.sqrt(np.mean(low ** 2)) < 0.05
    else:
        assert np.sqrt(np.mean(low ** 2)) < np.sqrt(np.mean(unruled_low ** 2)) - 0.05


def test_a_smooth_dem_renders_as_without_the_rule_bit_for_bit(tmp_path):
    dem = _dem(tmp_path / "smooth.tif", 0.0)
    result = api.render(dem, **VIEW)
    assert result.read_levels and "relief" not in result.metadata["DEM_READ"]
    unruled = api.render(dem, sampling={"lod_relief": False}, **VIEW)
    assert result.view.tobytes() == unruled.view.tobytes()
    assert result.skyline.tobytes() == unruled.skyline.tobytes()


def test_levels_read_apart_are_planned_and_read_again_farther_out(tmp_path):
    """Hills with 2 m of noise on every cell: lod_pixels is lowered (to about 0.56) but two levels still
    serve, so the levels are planned again, level 1 from farther out, and read again; the skyline lies
    nearer that of the full-resolution render than without the rule, and within 0.1 px of it on average."""
    dem = _dem(tmp_path / "rough.tif", 2.0)
    result = api.render(dem, **VIEW)
    exact = api.render(dem, sampling={"lod": False}, **VIEW)
    unruled = api.render(dem, sampling={"lod_relief": False}, **VIEW)
    assert "lod_relief=False" in unruled.metadata["SAMPLING"].split(", ")
    assert result.relief_note.startswith("the far terrain read at finer levels of detail than asked, "
                                         "SAMPLING_LOD_PIXELS (lod_pixels) 0.")
    assert result.relief_note in result.metadata["DEM_READ"]
    lowered = float(result.relief_note.split("(lod_pixels) ")[1].split(" ")[0])
    assert f"lod_pixels={lowered}" in result.metadata["SAMPLING"].split(", ")
    assert len(result.read_levels) >= 2 and len(unruled.read_levels) >= 2
    assert result.read_levels[1].near > 1.5 * unruled.read_levels[1].near
    ground = (result.skyline < result.view.shape[0]) | (exact.skyline < exact.view.shape[0])

    def lowering(render):
        low = render.skyline[ground] - exact.skyline[ground]
        return float(np.sqrt(np.mean(low ** 2))), float(np.mean(low))

    (rms, mean), (unruled_rms, _) = lowering(result), lowering(unruled)
    assert rms < unruled_rms - 0.02
    assert 0.0 < mean < 0.1


def test_lod_relief_must_be_true_or_false(tmp_path):
    dem = _dem(tmp_path / "smooth.tif", 0.0)
    with pytest.raises(api.ParameterError, match=r"SAMPLING: lod_relief must be True or False; got 'no'"):
        api.render(dem, sampling={"lod_relief": "no"}, **VIEW)


def test_lod_pixels_is_lowered_no_lower_than_processing_takes(tmp_path):
    """Asked for 0.2 on hills with 30 m of noise on every cell, which call for far less, in a view 150 px wide
    (whose levels start within the reach even at 0.2): lowered to 0.1, the least SAMPLING_LOD_PIXELS takes,
    so that what the note names can be asked for."""
    dem = _dem(tmp_path / "very_rough.tif", 30.0)
    result = api.render(dem, sampling={"lod_pixels": 0.2}, **{**VIEW, "image_width": 150})
    assert ("SAMPLING_LOD_PIXELS (lod_pixels) 0.1 instead of 0.2, the lowest it goes (a quarter of the value "
            "asked, 0.1 at least)") in result.relief_note
    assert "lod_pixels=0.1" in result.metadata["SAMPLING"].split(", ")
    assert "lod_relief=True" in result.metadata["SAMPLING"].split(", ")
