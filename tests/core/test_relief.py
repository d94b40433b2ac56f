"""The relief below the levels' cells (levels.level_relief, window_reliefs, plan_reliefs,
relief_lod_pixels): a level's node is the mean of its block, which lies below the block's peaks, so
where the DEM holds relief finer than a level's cells the render lowers lod_pixels, reading that level
farther out, and DEM_READ says so; a smooth DEM renders as it would without the rule, bit for bit. The
relief sampled before levels read apart are planned (relief_sample_windows, sampled_reliefs) plans a
rough DEM lowered from the start; the relief measured on the levels read has them read again where the
samples missed it."""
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
    floor = ", the lowest it goes (a quarter of the value asked, 0.1 at least; at 0.75 the relief still lowers the " \
        "far skyline by about 0." if lod_pixels == 3.0 else ""
    assert (f"the far terrain read at finer levels of detail than asked, SAMPLING_LOD_PIXELS (lod_pixels) {lowered:g} "
            f"instead of {lod_pixels:g}{floor}") in described
    assert (f": at {lod_pixels:g} the DEM's relief finer than the levels' cells would have lowered the far skyline "
            "by about ") in described
    exact = api.render(dem, sampling={"lod": False}, **VIEW)
    ground = (result.skyline < result.view.shape[0]) | (exact.skyline < exact.view.shape[0])
    assert ground.mean() > 0.5
    unruled = api.render(dem, sampling={**sampling, "lod_relief": False}, **VIEW)
    assert unruled.relief_note.startswith(f"at SAMPLING_LOD_PIXELS (lod_pixels) {lod_pixels:g} the DEM's relief finer "
                                          "than the levels' cells lowers the far skyline by about ")
    assert unruled.relief_note.endswith("; SAMPLING_LOD_RELIEF (lod_relief) is off, so lod_pixels stays as asked (the "
                                        f"relief of the levels read calls for about {lowered:g})")
    assert unruled.relief_note in unruled.metadata["DEM_READ"] and not unruled.relief_kept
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


def test_levels_read_apart_are_planned_farther_out(tmp_path):
    """Hills with 2 m of noise on every cell: lod_pixels is lowered (to about 0.56) but two levels still
    serve, so the levels are planned with level 1 from farther out (planned so from the samples, and read
    once: test_a_rough_dem_is_planned_lowered_from_its_samples_and_read_once); the skyline lies nearer
    that of the full-resolution render than without the rule, and within 0.1 px of it on average."""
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


def test_the_api_switches_must_be_true_or_false(tmp_path):
    """lod_relief and curvature take True and False, numpy's bools and 0 and 1, as the core's own
    switches (lod) do; a text, which Python takes for true ('no' too), is refused."""
    dem = _dem(tmp_path / "smooth.tif", 0.0)
    for key, given in (("SAMPLING_LOD_RELIEF", {"sampling": {"lod_relief": "no"}}), ("CURVATURE", {"curvature": "no"}),
                       ("CURVATURE", {"curvature": 2})):
        with pytest.raises(api.ParameterError, match=rf"^{key}: ('no'|2) is not true or false; give True or False$"):
            api.render(dem, **given, **VIEW)
    with pytest.raises(api.ParameterError, match=r"^LOD: must be true or false; got 'no'$"):  # the core's own
        api.render(dem, sampling={"lod": "no"}, **VIEW)
    assert api.render(dem, curvature=0, sampling={"lod_relief": np.bool_(False)}, **VIEW).metadata["CURVATURE"] == "no"
    assert api.render(dem, curvature=1, sampling={"lod_relief": 0}, **VIEW).metadata["CURVATURE"] == "yes"


def test_lod_pixels_is_lowered_no_lower_than_processing_takes(tmp_path):
    """Asked for 0.2 on hills with 30 m of noise on every cell, which call for far less, in a view 150 px wide
    (whose levels start within the reach even at 0.2): lowered to 0.1, the least SAMPLING_LOD_PIXELS takes,
    so that what the note names can be asked for."""
    dem = _dem(tmp_path / "very_rough.tif", 30.0)
    result = api.render(dem, sampling={"lod_pixels": 0.2}, **{**VIEW, "image_width": 150})
    assert ("SAMPLING_LOD_PIXELS (lod_pixels) 0.1 instead of 0.2, the lowest it goes (a quarter of the value "
            "asked, 0.1 at least; at 0.1 the relief still lowers the far skyline by about ") in result.relief_note
    assert "lod_pixels=0.1" in result.metadata["SAMPLING"].split(", ")
    assert "lod_relief=True" in result.metadata["SAMPLING"].split(", ")


# The relief sampled before the levels are planned (levels.relief_sample_windows, sampled_reliefs), and the
# sampled cells taken by level 0 instead of read again (levels._around_known, read_levels' known).

HALF_FOV = math.degrees(math.atan(18.0 / 34.0))  # half the field of view of the default camera (34 mm, 36 mm film)


def _info(width, height):
    from perspective_relief import raster_io

    return raster_io.RasterInfo(path="", width=width, height=height, band_count=1, geotransform=GEOTRANSFORM,
                                crs_wkt="", nodata=None, data_type="Float32")


def _frame():
    from perspective_relief import frames

    return frames.observer_frame("EPSG:32635", *VIEW["observer"])


def test_sample_windows_are_whole_blocks_on_a_grid_of_their_own_within_the_decode_budget():
    """From the observer (col 160, row 3000 of 5 m cells) at 4 km toward azimuth 40, two windows two thirds of
    the half angle either side: whole 256 x 256 blocks; one 512 x 512 block where the blocks are that
    large (the budget, 2^18 cells, holds one); none where a block is a strip across a DEM wider than the
    budget allows."""
    info, frame = _info(3071, 3069), _frame()
    windows = levels.relief_sample_windows(info, (256, 256), frame, 40.0, 30.0, 4000.0)
    assert len(windows) == levels.RELIEF_SAMPLES == 2
    for window, azimuth in zip(windows, (40.0 - 20.0, 40.0 + 20.0)):
        assert window.xoff % 256 == 0 and window.yoff % 256 == 0 and window.xsize == window.ysize == 256
        col = 160 + 4000.0 * math.sin(math.radians(azimuth)) / 5.0
        row = 3000 - 4000.0 * math.cos(math.radians(azimuth)) / 5.0
        assert window.xoff <= col < window.xoff + 256 and window.yoff <= row < window.yoff + 256
    (large,) = levels.relief_sample_windows(info, (512, 512), frame, 40.0, 30.0, 4000.0)
    assert large.xoff % 512 == 0 and large.yoff % 512 == 0 and large.xsize == large.ysize == 512
    assert levels.relief_sample_windows(info, (3071, 1), frame, 40.0, 30.0, 4000.0) == []
    assert levels.relief_sample_windows(info, (256, 256), frame, 220.0, 30.0, 4000.0) == []  # off the DEM


def test_sampled_relief_is_the_least_of_the_windows(tmp_path):
    """A checkerboard of +-2.5 m on a plane gives 2.5 m below level 1's cells and none below level 2's;
    where one window is the checkerboard and the other the plane, the least, none."""
    y, x = np.mgrid[0:3069, 0:3071]
    plane = 500.0 + 0.07 * x - 0.03 * y
    board = plane + 2.5 * np.where((x + y) % 2, 1.0, -1.0)
    info, frame = _info(3071, 3069), _frame()
    path = str(write_geotiff(tmp_path / "board.tif", board.astype(np.float32), GEOTRANSFORM, 32635,
                             options=["TILED=YES"]))
    reliefs, cells = levels.sampled_reliefs(path, 1, info, frame, 40.0, 30.0, 4000.0)
    assert reliefs[0] == pytest.approx(2.5, abs=1e-3) and reliefs[1] < 1e-3
    windows = [window for window, _ in cells]
    assert windows == levels.relief_sample_windows(info, (256, 256), frame, 40.0, 30.0, 4000.0)
    for window, heights in cells:
        expected = board[window.yoff:window.yoff + window.ysize, window.xoff:window.xoff + window.xsize]
        assert heights.tobytes() == expected.astype(np.float32).tobytes()
    first = windows[0]
    mixed = plane.copy()
    mixed[first.yoff:first.yoff + first.ysize, first.xoff:first.xoff + first.xsize] = \
        board[first.yoff:first.yoff + first.ysize, first.xoff:first.xoff + first.xsize]
    path = str(write_geotiff(tmp_path / "mixed.tif", mixed.astype(np.float32), GEOTRANSFORM, 32635,
                             options=["TILED=YES"]))
    reliefs, _ = levels.sampled_reliefs(path, 1, info, frame, 40.0, 30.0, 4000.0)
    assert max(reliefs) < 1e-3


def test_known_cells_are_copied_and_the_rest_read_in_whole_blocks():
    """A window of 4 x 3 blocks of 256 holding two known blocks: the parts tile it once over, the known
    ones carry their values, and every part to read is of whole blocks."""
    from perspective_relief import raster_io

    known = [(raster_io.Window(256, 256, 256, 256), np.full((256, 256), 1.0, np.float32)),
             (raster_io.Window(768, 0, 256, 256), np.full((256, 256), 2.0, np.float32)),
             (raster_io.Window(2048, 0, 256, 256), np.full((256, 256), 3.0, np.float32))]  # outside the window
    parts = levels._around_known(0, 1024, 0, 768, known)
    covered = np.zeros((768, 1024), np.int64)
    values = np.zeros((768, 1024), np.float32)
    for col, cols, row, rows, part in parts:
        covered[row:row + rows, col:col + cols] += 1
        if part is None:
            assert col % 256 == cols % 256 == row % 256 == rows % 256 == 0
        else:
            values[row:row + rows, col:col + cols] = part
    assert (covered == 1).all()
    assert (values[256:512, 256:512] == 1.0).all() and (values[0:256, 768:1024] == 2.0).all()
    assert np.count_nonzero(values) == 2 * 256 * 256
    assert levels._around_known(0, 1024, 0, 768, known[2:]) == [(0, 1024, 0, 768, None)]


def test_level_0_takes_the_sampled_cells_instead_of_reading_them(tmp_path, monkeypatch):
    """The cells the samples read, given to the levels' read: level 0 copies them (values marked here, which
    land where the windows are) and reads none of their cells, and with the cells as read every level is
    what a read without them gives, bit for bit."""
    from perspective_relief import raster_io

    dem = _dem(tmp_path / "smooth.tif", 0.0)
    calls = []
    read_levels = levels.read_levels
    monkeypatch.setattr(levels, "read_levels", lambda *args, **kwargs: calls.append((args, kwargs)) or
                        read_levels(*args, **kwargs))
    api.render(dem, **VIEW)
    monkeypatch.setattr(levels, "read_levels", read_levels)
    (args, kwargs), = calls
    path, band, plan = args
    known = kwargs["known"]
    level_0 = plan.levels[0].window
    assert len(known) == levels.RELIEF_SAMPLES and all(  # each overlaps level 0 (at its far end)
        w.xoff < level_0.xoff + level_0.xsize and level_0.xoff < w.xoff + w.xsize and
        w.yoff < level_0.yoff + level_0.ysize and level_0.yoff < w.yoff + w.ysize for w, _ in known)
    read_windows = []
    read_converted = raster_io.read_converted
    monkeypatch.setattr(raster_io, "read_converted", lambda band_, window, *rest, **kw: read_windows.append(window) or
                        read_converted(band_, window, *rest, **kw))
    marked = [(w, np.full_like(values, -7.0)) for w, values in known]
    grid = levels.read_levels(path, band, levels.LevelPlan(plan.frame, plan.levels[:1]), known=marked)[0]
    monkeypatch.setattr(raster_io, "read_converted", read_converted)
    for w, _ in known:
        assert not [r for r in read_windows if r[0] < w.xoff + w.xsize and w.xoff < r[0] + r[2] and
                    r[1] < w.yoff + w.ysize and w.yoff < r[1] + r[3]], w
        top, left = max(w.yoff, level_0.yoff) - level_0.yoff, max(w.xoff, level_0.xoff) - level_0.xoff
        assert grid[top, left] == -7.0
    assert np.count_nonzero(grid == -7.0) > 0
    taken = levels.read_levels(path, band, plan, known=known)
    read = levels.read_levels(path, band, plan)
    assert len(taken) == len(read) >= 2
    assert all(a.tobytes() == b.tobytes() for a, b in zip(taken, read))


def test_the_samples_count_only_the_levels_the_view_has(tmp_path, monkeypatch):
    """Over 10 km the view has two levels, 0 and 1: the samples' relief below level 2's cells, however large,
    lowers nothing (only the relief below level 1's counts)."""
    dem = _dem(tmp_path / "smooth.tif", 0.0)
    sampled = api._sampled_reliefs
    monkeypatch.setattr(api, "_sampled_reliefs", lambda *args: ([0.0, 100.0], sampled(*args)[1]))
    result = api.render(dem, **{**VIEW, "max_distance": 10000.0})
    assert result.levels == 2 and result.relief_note == ""


def _read_count(monkeypatch):
    calls = []
    read_levels = levels.read_levels
    monkeypatch.setattr(levels, "read_levels", lambda *args, **kwargs: calls.append(args[2]) or
                        read_levels(*args, **kwargs))
    return calls


def test_a_rough_dem_is_planned_lowered_from_its_samples_and_read_once(tmp_path, monkeypatch):
    """Hills with 2 m of noise on every cell: the samples call for lod_pixels lowered, so the levels are
    planned lowered and read once."""
    dem = _dem(tmp_path / "rough.tif", 2.0)
    plans = _read_count(monkeypatch)
    result = api.render(dem, **VIEW)
    assert len(plans) == 1 and "(lod_pixels) 0." in result.relief_note


def test_relief_the_samples_miss_is_found_in_the_levels_read_and_they_are_read_again(tmp_path, monkeypatch):
    """Hills with 2 m of noise everywhere but within 1.5 km of the distance where level 1 starts, where the
    samples lie: they see none, so the levels are planned as asked; the levels read show it, and they are
    planned again with lod_pixels lowered, and read again."""
    y, x = np.mgrid[0:3069, 0:3071].astype(np.float32)
    z = 400.0 + 60.0 * np.sin(x / 97.0) * np.cos(y / 131.0) + 25.0 * np.sin((x + 2 * y) / 41.0)
    start = api.render(_dem(tmp_path / "smooth.tif", 0.0), **VIEW).read_levels[1].near + \
        levels.BAND_MARGIN_CELLS * 2 * 5.0  # level 1's band reaches nearer by its margin
    distance = np.hypot(x * 5.0 - 800.0, (y - 3000.0) * 5.0)
    noise = np.random.default_rng(7).normal(0.0, 2.0, z.shape).astype(np.float32)
    z += np.where(np.abs(distance - start) > 1500.0, noise, 0.0).astype(np.float32)
    dem = str(write_geotiff(tmp_path / "patchy.tif", z, GEOTRANSFORM, 32635, options=["TILED=YES"]))
    info = api.raster_io.describe(dem, 1)
    sampled, _ = levels.sampled_reliefs(dem, 1, info, _frame(), VIEW["azimuth"], HALF_FOV, start)
    assert levels.relief_lod_pixels(sampled, 5.0, 1.0)[0] >= levels.RELIEF_LOWER  # they call for no lowering
    plans = _read_count(monkeypatch)
    result = api.render(dem, **VIEW)
    assert len(plans) == 2 and plans[1].levels[1].near > 1.2 * plans[0].levels[1].near  # farther out
    assert "(lod_pixels) 0." in result.relief_note and result.relief_note in result.metadata["DEM_READ"]


def test_a_lowering_the_samples_called_for_and_the_levels_read_do_not_stays_and_says_so(tmp_path, monkeypatch):
    """Smooth hills whose samples are made to give 2 m of relief below levels 1 and 2: the levels are planned
    lowered and read once; the levels read show no such relief, and rather than read them again at the value
    asked, the render keeps them and its note says that the samples called for it."""
    dem = _dem(tmp_path / "smooth.tif", 0.0)
    sampled = api._sampled_reliefs
    monkeypatch.setattr(api, "_sampled_reliefs", lambda *args: ([2.0, 2.0], sampled(*args)[1]))
    plans = _read_count(monkeypatch)
    result = api.render(dem, **VIEW)
    assert len(plans) == 1
    assert result.relief_note.startswith("the far terrain read at finer levels of detail than asked, "
                                         "SAMPLING_LOD_PIXELS (lod_pixels) 0.5 instead of 1: the relief of the blocks "
                                         "of the DEM sampled where level 1 starts called for it, though over the levels "
                                         "read, at 1, the relief finer than their cells would have lowered the far "
                                         "skyline by about 0."), result.relief_note
    assert result.relief_note.endswith(" px only") and result.relief_note in result.metadata["DEM_READ"]
    assert "lod_pixels=0.5" in result.metadata["SAMPLING"].split(", ")


def test_the_footprint_is_tested_against_the_terrain_at_full_resolution(tmp_path):
    """Hills with 2 m of noise on every cell: the levels' means lower the far terrain, so the footprint of a
    render with levels of detail would count cells seen that the full-resolution terrain hides. A render
    asked for the footprint marches at full resolution (SAMPLING records lod=False, DEM_READ says why):
    its footprint is that of a render asked for lod False, bit for bit, and fewer cells are seen than
    with the levels kept (sampling lod True)."""
    dem = _dem(tmp_path / "rough.tif", 2.0)
    outputs = ("view", "classes", "footprint")
    result = api.render(dem, outputs=outputs, **VIEW)
    exact = api.render(dem, outputs=outputs, sampling={"lod": False}, **VIEW)
    assert result.footprint.tobytes() == exact.footprint.tobytes() and result.view.tobytes() == exact.view.tobytes()
    assert "lod=False" in result.metadata["SAMPLING"].split(", ")
    assert "the footprint is tested against the terrain at full resolution out to the reach" in \
        result.metadata["DEM_READ"]
    plain = api.render(dem, outputs=("view", "classes"), **VIEW)
    assert "lod=True" in plain.metadata["SAMPLING"].split(", ") and plain.levels > 1
    kept = api.render(dem, outputs=outputs, sampling={"lod": True}, **VIEW)
    assert kept.levels > 1 and "the footprint is tested" not in kept.metadata["DEM_READ"]

    def seen(render):
        return int(np.count_nonzero((render.footprint >= 1) & (render.footprint <= 16)))

    assert seen(kept) > 1.1 * seen(result) > 0  # 1.28 times here
