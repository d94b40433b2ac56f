"""The contract of the extension module: argument checks, GIL release, cancellation."""
import threading
import time

import numpy as np
import pytest

from perspective_relief import _core

BREAKS = [100.0 * (k + 1) for k in range(15)]


def frame_map(cell=10.0, half=50, extent=2000.0):
    """A lattice for a DEM of (2 half + 1)^2 cells of `cell` metres centred on the observer."""
    step = 50.0
    xs = np.arange(-extent, extent + step, step)
    x, y = np.meshgrid(xs, xs)
    return (np.ascontiguousarray(x / cell + half), np.ascontiguousarray(half - y / cell), (xs[0], xs[0]), step)


def flat(n=101, value=0.0):
    return np.full((n, n), value, dtype=np.float32)


def render(dem=None, shade=None, **kwargs):
    dem = flat() if dem is None else dem
    shade = np.full(dem.shape, 128.0, np.float32) if shade is None else shade
    col, row, origin, step = frame_map()
    options = dict(image_width=120, image_height=80, max_distance=400.0, cell_size=10.0, breaks=BREAKS)
    options.update(kwargs)
    return _core.render(dem, shade, col, row, origin, step, **options)


def test_outputs_have_the_image_shape_and_types():
    out = render()
    assert out["view"].shape == (80, 120) and out["view"].dtype == np.uint8
    assert out["distance"].dtype == np.float32 and out["classes"].dtype == np.uint8
    assert out["skyline"].shape == (120,)
    assert out["ground_height"] == pytest.approx(0.0)


def test_unwanted_outputs_are_none_and_shade_may_be_omitted():
    col, row, origin, step = frame_map()
    out = _core.render(flat(), None, col, row, origin, step, image_width=40, image_height=30, breaks=BREAKS,
                       want_view=False, want_classes=False, cell_size=10.0, max_distance=300.0)
    assert out["view"] is None and out["classes"] is None
    assert out["distance"].shape == (30, 40)


@pytest.mark.parametrize("dem, message", [
    (np.zeros((10, 10), np.float64), "dtype"),
    (np.zeros((10,), np.float32), "2-D"),
    (np.zeros((10, 10), np.float32)[:, ::2], "C-contiguous"),
    ([[0.0, 1.0], [2.0, 3.0]], "numpy array"),
])
def test_bad_arrays_raise_value_error_naming_the_argument(dem, message):
    with pytest.raises(ValueError, match=message):
        render(dem=dem, shade=np.zeros((10, 10), np.float32))


def test_shade_must_match_the_dem():
    with pytest.raises(ValueError, match="shade"):
        render(shade=np.zeros((5, 5), np.float32))


def test_breaks_must_be_fifteen_and_increasing():
    with pytest.raises(ValueError, match="15"):
        render(breaks=[1.0, 2.0])
    with pytest.raises(ValueError, match="distance_breaks"):
        render(breaks=BREAKS[::-1])


@pytest.mark.parametrize("key, value, name", [
    ("focal_length", 0.0, "focal_length"), ("film_width", -1.0, "film_width"),
    ("max_distance", 0.0, "max_distance"), ("min_step", 0.0, "min_step"), ("image_width", 0, "image_width"),
])
def test_invalid_parameters_raise_value_error(key, value, name):
    with pytest.raises(ValueError, match=name):
        render(**{key: value})


@pytest.mark.parametrize("key, value", [("max_distance", 0.0), ("min_step", 0.0), ("film_width", -1.0),
                                        ("focal_length", -1.0)])
def test_a_rejected_option_carries_its_name_and_reason(key, value):
    with pytest.raises(_core.InvalidArgument) as caught:
        render(**{key: value})
    assert isinstance(caught.value, ValueError)
    assert caught.value.field == key
    assert str(caught.value) == f"{key}: {caught.value.reason}"
    assert caught.value.reason and not caught.value.reason.startswith(key)


def test_observer_on_nodata_is_refused():
    dem = flat()
    dem[50, 50] = np.nan
    with pytest.raises(ValueError, match="observer"):
        render(dem=dem)


def test_unknown_schedule_is_refused():
    with pytest.raises(ValueError, match="schedule"):
        render(schedule="random")


def test_progress_reports_and_false_cancels():
    seen = []
    render(progress=lambda f: seen.append(f))
    assert seen and seen[-1] == 1.0 and all(0.0 <= f <= 1.0 for f in seen)
    with pytest.raises(_core.Cancelled):
        render(progress=lambda f: False)


def test_an_exception_in_progress_propagates():
    def boom(fraction):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        render(progress=boom)


def test_the_gil_is_released_while_rendering():
    """Another Python thread keeps running during a render of a few tenths of a second (fine steps)."""
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    worker = threading.Thread(target=count)
    started = time.perf_counter()
    worker.start()
    render(image_width=2000, image_height=1300, max_distance=2000.0, threads=1, early_exit=False, growth_pixels=1.0,
           min_growth=0.0)
    elapsed = time.perf_counter() - started
    stop.set()
    worker.join()
    during = [t for t in ticks if started < t < started + elapsed]
    assert elapsed > 0.05
    # With the GIL held, the counter could not tick at all during the render.
    assert len(during) > 10


def test_keyword_only_options():
    col, row, origin, step = frame_map()
    with pytest.raises(TypeError):
        _core.render(flat(), flat(), col, row, origin, step, 34.0)


def test_hillshade_of_a_flat_grid_is_sin_altitude():
    out = _core.hillshade(flat(5), light_azimuth=315.0, light_altitude=30.0)
    np.testing.assert_allclose(out, 255.0 * 0.5, atol=1e-3)


def test_hillshade_of_a_plane_facing_the_light():
    """A plane rising eastward at slope 1 faces west: lit from the west at 45 degrees, n . l = 1."""
    cell = 10.0
    x = np.arange(7) * cell
    dem = np.ascontiguousarray(np.tile(x, (7, 1)), dtype=np.float32)
    out = _core.hillshade(dem, light_azimuth=270.0, light_altitude=45.0, dx_dcol=cell, dy_drow=-cell)
    np.testing.assert_allclose(out[1:-1, 1:-1], 255.0, atol=1e-3)
    lit_from_east = _core.hillshade(dem, light_azimuth=90.0, light_altitude=45.0, dx_dcol=cell, dy_drow=-cell)
    np.testing.assert_allclose(lit_from_east[1:-1, 1:-1], 0.0, atol=1e-3)


def test_hillshade_keeps_nodata():
    dem = flat(5)
    dem[2, 2] = np.nan
    out = _core.hillshade(dem)
    assert np.isnan(out[2, 2]) and np.isfinite(out[0, 0])
