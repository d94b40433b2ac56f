"""The contract of the extension module: the option objects, argument checks, GIL release, cancellation."""
import math
import threading
import time

import numpy as np
import pytest

from perspective_relief import _core

BREAKS = [100.0 * (k + 1) for k in range(15)]
CAMERA_KEYS = ("focal_length", "film_width", "image_width", "image_height", "azimuth", "projection")
RENDER_KEYS = ("want_view", "want_distance", "want_classes", "want_profile", "progress")


def frame_map(cell=10.0, half=50, extent=2000.0):
    """A lattice for a DEM of (2 half + 1)^2 cells of `cell` metres centred on the observer."""
    step = 50.0
    xs = np.arange(-extent, extent + step, step)
    x, y = np.meshgrid(xs, xs)
    return (np.ascontiguousarray(x / cell + half), np.ascontiguousarray(half - y / cell), (xs[0], xs[0]), step)


def flat(n=101, value=0.0):
    return np.full((n, n), value, dtype=np.float32)


def objects(**kwargs):
    """The Camera and Options of a small test render, with `kwargs` set on the one they belong to."""
    camera = dict(image_width=120, image_height=80)
    options = dict(reach=400.0, cell_size=10.0, breaks=BREAKS)
    for key, value in kwargs.items():
        (camera if key in CAMERA_KEYS else options)[key] = value
    return _core.Camera(**camera), _core.Options(**options)


def render(dem=None, shade=None, **kwargs):
    dem = flat() if dem is None else dem
    shade = np.full(dem.shape, 128.0, np.float32) if shade is None else shade
    col, row, origin, step = frame_map()
    wants = {key: kwargs.pop(key) for key in RENDER_KEYS if key in kwargs}
    camera, options = objects(**kwargs)
    return _core.render(dem, shade, col, row, origin, step, camera=camera, options=options, **wants)


def test_outputs_have_the_image_shape_and_types():
    out = render()
    assert out["view"].shape == (80, 120) and out["view"].dtype == np.uint8
    assert out["distance"].dtype == np.float32 and out["classes"].dtype == np.uint8
    assert out["skyline"].shape == (120,)
    assert out["ground_height"] == pytest.approx(0.0)


def test_unwanted_outputs_are_none_and_shade_may_be_omitted():
    col, row, origin, step = frame_map()
    camera, options = objects(image_width=40, image_height=30, reach=300.0)
    out = _core.render(flat(), None, col, row, origin, step, camera=camera, options=options, want_view=False,
                       want_classes=False)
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
    ("reach", 0.0, "reach"), ("min_step", 0.0, "min_step"), ("image_width", 0, "image_width"),
    ("min_step", 1e-7, "min_step"), ("projection", "fisheye", "projection"),
])
def test_invalid_parameters_raise_value_error(key, value, name):
    with pytest.raises(ValueError, match=name):
        render(**{key: value})


@pytest.mark.parametrize("key, value", [("reach", 0.0), ("min_step", 0.0), ("film_width", -1.0),
                                        ("focal_length", -1.0), ("min_step", 1e-7), ("threads", -1)])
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
    render(image_width=2000, image_height=1300, reach=2000.0, threads=1, early_exit=False, growth_pixels=1.0,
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
    camera, options = objects()
    with pytest.raises(TypeError):
        _core.render(flat(), flat(), col, row, origin, step, camera, options)
    with pytest.raises(TypeError):
        _core.Camera(34.0)


def test_render_takes_a_camera_and_options_objects():
    col, row, origin, step = frame_map()
    camera, options = objects()
    with pytest.raises(TypeError):
        _core.render(flat(), flat(), col, row, origin, step, options=options)
    with pytest.raises(TypeError):
        _core.render(flat(), flat(), col, row, origin, step, camera=camera, options={"reach": 400.0})
    with pytest.raises(TypeError):
        _core.render(flat(), flat(), col, row, origin, step, camera=options, options=camera)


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


# --- the option objects ------------------------------------------------------------------------

REQUIRED = {_core.Camera: {}, _core.Options: {"breaks": BREAKS},
            _core.FootprintOptions: {"eye": 0.0, "reach": 100.0, "breaks": BREAKS}}


def test_the_objects_hold_the_cores_defaults():
    camera = _core.Camera()
    assert (camera.focal_length, camera.film_width, camera.image_width, camera.image_height) == (34.0, 36.0, 1200, 800)
    assert camera.azimuth == 0.0 and camera.projection == "planar"
    options = _core.Options(breaks=BREAKS)
    for key, value in _core.SAMPLING_DEFAULTS.items():
        assert getattr(options, key) == value, key
    assert options.reach == 15000.0 and options.curvature and options.lod and options.threads == 0
    assert options.schedule == "exponential" and options.column_order == "adjacent"
    assert math.isnan(options.nodata_top)
    footprint = _core.FootprintOptions(eye=2.0, reach=500.0, breaks=BREAKS)
    assert (footprint.eye, footprint.drop_factor, footprint.reach) == (2.0, 0.0, 500.0)


def test_attributes_read_back_what_was_set():
    camera = _core.Camera(azimuth=30.0, projection="cylindrical", image_width=np.int64(640))
    assert camera.azimuth == 30.0 and camera.projection == "cylindrical" and camera.image_width == 640
    camera.focal_length = 50
    assert camera.focal_length == 50.0 and isinstance(camera.focal_length, float)
    options = _core.Options(breaks=tuple(BREAKS), reach=np.float32(250.0), lod=np.False_, refine_peaks=0)
    assert options.breaks == BREAKS and options.reach == 250.0
    assert options.lod is False and options.refine_peaks is False
    options.schedule = "uniform"
    options.breaks = [b / 2 for b in BREAKS]
    assert options.schedule == "uniform" and options.breaks[-1] == BREAKS[-1] / 2
    assert "reach=250.0" in repr(options) and "schedule='uniform'" in repr(options)
    assert repr(camera).startswith("Camera(focal_length=50.0, ")


@pytest.mark.parametrize("kind, key, value", [
    (_core.Camera, "focal_length", "34"), (_core.Camera, "focal_length", None), (_core.Camera, "image_width", 1.5),
    (_core.Camera, "image_height", "800"), (_core.Camera, "azimuth", [0.0]), (_core.Camera, "projection", 0),
    (_core.Options, "reach", "far"), (_core.Options, "curvature", "yes"), (_core.Options, "lod", 2),
    (_core.Options, "schedule", None), (_core.Options, "threads", 2.0), (_core.Options, "breaks", "100,200"),
    (_core.Options, "breaks", BREAKS[:-1] + ["far"]), (_core.FootprintOptions, "eye", "high"),
])
def test_a_value_of_the_wrong_type_is_refused_naming_its_field(kind, key, value):
    with pytest.raises(_core.InvalidArgument) as caught:
        kind(**{**REQUIRED[kind], key: value})
    assert caught.value.field == key
    assert str(caught.value) == f"{key}: {caught.value.reason}"


@pytest.mark.parametrize("kind, key, value", [
    (_core.Camera, "focal_length", 0.0), (_core.Camera, "film_width", math.inf), (_core.Camera, "image_width", 0),
    (_core.Camera, "image_height", -3), (_core.Camera, "image_width", 2 ** 40), (_core.Camera, "azimuth", math.nan),
    (_core.Camera, "projection", "fisheye"), (_core.Options, "reach", 0.0), (_core.Options, "reach", math.nan),
    (_core.Options, "observer_height", math.inf), (_core.Options, "earth_radius", -1.0),
    (_core.Options, "min_growth", -0.1), (_core.Options, "cell_size", 0.0), (_core.Options, "lod_pixels", 0.0),
    (_core.Options, "threads", -1), (_core.Options, "nodata_top", math.inf), (_core.Options, "nodata_top", -math.inf),
    (_core.Options, "schedule", "random"), (_core.Options, "column_order", "spiral"),
    (_core.Options, "breaks", BREAKS[:14]), (_core.FootprintOptions, "reach", -5.0),
    (_core.FootprintOptions, "drop_factor", -1e-8),
])
def test_a_value_out_of_range_is_refused_naming_its_field(kind, key, value):
    target = kind(**REQUIRED[kind])
    before = getattr(target, key)
    with pytest.raises(_core.InvalidArgument) as caught:
        setattr(target, key, value)
    assert isinstance(caught.value, ValueError) and caught.value.field == key
    assert caught.value.reason and str(caught.value) == f"{key}: {caught.value.reason}"
    after = getattr(target, key)  # a refused value leaves the attribute as it was (NaN included)
    assert after == before or (isinstance(before, float) and math.isnan(before) and math.isnan(after))


def test_nodata_top_is_the_height_nodata_may_hide():
    """Flat ground at 0 m, nodata beyond 200 m north (node rows < 30 of 101, the observer at row 50), eye
    1.5 m up: by default (NaN) nodata may hide terrain as high as the grid's highest, 0 m, below the eye;
    with nodata_top = 50 m, each column is a gap up to where 50 m stands from one step (5 m) before the
    first sample that reads nodata: tan = (50 - 1.5) / 197.5 m (within the step), 0.2456, which is
    0.2456 * 34 mm / 0.3 mm = 27.8 px above the horizon at row 40: row 12.2 in the middle column."""
    dem = flat()
    dem[:30, :] = np.nan
    default = render(dem=dem, azimuth=0.0)
    raised = render(dem=dem, azimuth=0.0, nodata_top=50.0)
    gaps_default, gaps_raised = (r["classes"] == _core.GAP_CLASS for r in (default, raised))
    assert gaps_default.sum() < 0.25 * gaps_raised.sum()
    first = np.flatnonzero(gaps_raised[:, 60])
    assert first.size and abs((first[0] + 0.5) - 12.2) <= 1.0
    assert np.array_equal(np.flatnonzero(gaps_raised[:, 60]), np.arange(first[0], first[-1] + 1))
    same = render(dem=dem, azimuth=0.0, nodata_top=0.0)  # the grid's highest, given
    assert np.array_equal(same["classes"], default["classes"]) and np.array_equal(same["view"], default["view"])


def test_a_missing_required_field_or_an_unknown_one_is_a_type_error():
    with pytest.raises(TypeError, match="breaks"):
        _core.Options(reach=400.0)
    with pytest.raises(TypeError, match="reach"):
        _core.FootprintOptions(eye=1.5, breaks=BREAKS)
    with pytest.raises(TypeError, match="max_distance"):
        _core.Options(breaks=BREAKS, max_distance=400.0)
    with pytest.raises(TypeError, match="focal"):
        _core.Camera(focal=34.0)


def test_the_core_checks_what_the_fields_alone_do_not():
    """A cylindrical film of more than 360 degrees, or breaks that do not increase, pass the attributes'
    checks and are refused by the core, naming the field."""
    with pytest.raises(_core.InvalidArgument) as caught:
        render(projection="cylindrical", focal_length=1.0, film_width=7.0)
    assert caught.value.field == "horizontal_fov"
    with pytest.raises(_core.InvalidArgument) as caught:
        render(breaks=BREAKS[::-1])
    assert caught.value.field == "distance_breaks"


def test_levels_of_detail_take_the_camera_and_options():
    camera, options = objects(image_width=1200, reach=100000.0)  # level k from 11.3 km x 2^k on
    assert _core.levels_of_detail(camera=camera, options=options) > 1
    options.lod = False
    assert _core.levels_of_detail(camera=camera, options=options) == 1
    options.lod = True
    options.reach = 1.0
    assert _core.levels_of_detail(camera=camera, options=options) == 1


def test_the_reach_bounds_the_distances_rendered():
    """The Options' reach is the distance marched: no pixel shows terrain farther than it."""
    near = render(reach=150.0, observer_height=5.0)
    far = render(reach=450.0, observer_height=5.0)
    assert np.nanmax(near["distance"]) <= 150.0 < np.nanmax(far["distance"]) <= 450.0


def cone(n=101, cell=10.0, height=60.0, radius=300.0):
    """A cone centred 250 m north of the observer (the grid's centre node), over a flat plain."""
    rows, cols = np.mgrid[0:n, 0:n]
    r = np.hypot((cols - n // 2) * cell, (n // 2 - rows) * cell - 250.0)
    return np.clip(height * (1.0 - r / radius), 0.0, None).astype(np.float32)


def lattice(n=101, cell=10.0):
    """The frame lattice of the cone's grid (the frame is the grid's, in metres about its centre)."""
    rows = np.array([0.0, n - 1.0])
    cols = np.array([0.0, n - 1.0])
    x = (np.array([[0.0, n - 1.0], [0.0, n - 1.0]]) - n // 2) * cell
    y = (n // 2 - np.array([[0.0, 0.0], [n - 1.0, n - 1.0]])) * cell
    return np.ascontiguousarray(x), np.ascontiguousarray(y), rows, cols


def test_a_footprint_asked_of_the_render_is_the_one_footprint_computes_from_its_profile():
    """The render's own footprint (footprint_lattice) equals _core.footprint given the profile the same
    render returns, cell for cell; cells behind the cone are hidden."""
    dem = cone()
    col, row, origin, step = frame_map()
    camera, options = objects(reach=480.0, observer_height=2.0)
    out = _core.render(dem, np.full(dem.shape, 128.0, np.float32), col, row, origin, step, camera=camera,
                       options=options, want_profile=True, footprint_lattice=lattice())
    profile = out["profile"]
    eye = out["ground_height"] + options.observer_height
    drop = (1.0 - options.refraction) / (2.0 * options.earth_radius)
    alone = _core.footprint(dem, *lattice(), profile["offsets"], profile["distance"], profile["tangent"],
                            out["classes"], camera=camera,
                            options=_core.FootprintOptions(eye=eye, drop_factor=drop, reach=options.reach,
                                                           breaks=BREAKS))
    np.testing.assert_array_equal(out["footprint"], alone)
    north = out["footprint"][:, 50]  # the column of cells due north, row 0 farthest
    assert (north[50 - 24:50 - 1] >= 1).all()  # the cone's near slope, up to its summit at 250 m, is seen
    assert (north[50 - 45:50 - 28] == 0).all()  # the far slope, 280 to 450 m out, is hidden behind it


def test_a_footprint_asked_of_the_render_needs_the_classes_and_a_lattice_of_four_arrays():
    col, row, origin, step = frame_map()
    camera, options = objects()
    with pytest.raises(ValueError, match="want_classes"):
        _core.render(flat(), None, col, row, origin, step, camera=camera, options=options, want_view=False,
                     want_classes=False, footprint_lattice=lattice())
    with pytest.raises(ValueError, match="footprint_lattice must be"):
        _core.render(flat(), None, col, row, origin, step, camera=camera, options=options, want_view=False,
                     footprint_lattice=lattice()[:3])


def test_a_profile_whose_offsets_decrease_is_refused():
    out = render(want_profile=True)
    offsets = out["profile"]["offsets"].copy()
    offsets[1] = offsets[2] + 1  # column 1 would end before it starts
    camera, _ = objects()
    options = _core.FootprintOptions(eye=1.5, reach=400.0, breaks=BREAKS)
    with pytest.raises(ValueError, match="never decrease"):
        _core.footprint(flat(), *lattice(), offsets, out["profile"]["distance"], out["profile"]["tangent"],
                        out["classes"], camera=camera, options=options)


def test_the_profile_of_one_render_is_its_own_after_another_and_inside_another():
    """A thread keeps its profile storage from one render to the next: a narrower render after a wider
    one, and the same render started from inside another's progress callback (which gets storage of
    its own), return the same profile and footprint, with no entry left from the other render."""
    dem, shade = cone(), np.full((101, 101), 128.0, np.float32)
    col, row, origin, step = frame_map()

    def run(width, **kwargs):
        camera, options = objects(image_width=width, image_height=width * 2 // 3, reach=480.0, observer_height=2.0)
        return _core.render(dem, shade, col, row, origin, step, camera=camera, options=options, want_profile=True,
                            footprint_lattice=lattice(), **kwargs)

    run(120)
    after = run(40)
    inside = []
    run(120, progress=lambda fraction: inside.append(run(40)) if not inside else None)
    for out in (after, inside[0]):
        assert out["profile"]["offsets"].shape == (41,)
    for key in ("offsets", "distance", "tangent"):
        np.testing.assert_array_equal(after["profile"][key], inside[0]["profile"][key])
    np.testing.assert_array_equal(after["footprint"], inside[0]["footprint"])


LIGHT = dict(light_azimuth=315.0, light_altitude=45.0, dx_dcol=10.0, dx_drow=0.0, dy_dcol=0.0, dy_drow=-10.0)


def test_a_hillshade_computed_where_read_needs_levels_and_its_six_numbers():
    col, row, origin, step = frame_map()
    camera, options = objects()
    one_grid = dict(camera=camera, options=options, shade_light=LIGHT)
    with pytest.raises(ValueError, match="shade_light needs dem as a list of levels"):
        _core.render(flat(), None, col, row, origin, step, **one_grid)
    levels = dict(camera=camera, options=options, origins=[(0, 0)], frame_shape=(101, 101))
    with pytest.raises(ValueError, match="shade_light needs 'dy_drow'"):
        _core.render([flat()], None, col, row, origin, step, shade_light={k: v for k, v in LIGHT.items()
                                                                            if k != "dy_drow"}, **levels)
    with pytest.raises(ValueError, match="shade_light: unknown key 'azimuth'"):
        _core.render([flat()], None, col, row, origin, step, shade_light=dict(LIGHT, azimuth=1.0), **levels)
    with pytest.raises(ValueError, match="or give shade_light"):
        _core.render([flat()], None, col, row, origin, step, **levels)
    with pytest.raises(ValueError, match="give shade or shade_light, not both"):
        _core.render([flat()], [flat()], col, row, origin, step, shade_light=LIGHT, **levels)
    with pytest.raises(ValueError, match="'light_altitude' must be a number"):
        _core.render([flat()], None, col, row, origin, step, shade_light=dict(LIGHT, light_altitude="high"),
                     **levels)
    with pytest.raises(ValueError, match="shade_light must be a dict"):
        _core.render([flat()], None, col, row, origin, step, shade_light=[1.0], **levels)


def test_a_hillshade_computed_where_read_is_the_hillshade_given_bit_for_bit():
    """Levels read apart: the view with each level's hillshade computed where the samples read it is the
    view with the hillshade of every level given (_core.hillshade, cell vectors 2^k times level 0's)."""
    n = 301  # 3 km a side, at 10 m: hills, and a hole of nodata in view
    rows, cols = np.mgrid[0:n, 0:n]
    z = (40.0 + 25.0 * np.sin(cols / 9.0) * np.cos(rows / 7.0) + 0.05 * (n - rows) * 10.0).astype(np.float32)
    z[70:90, 160:185] = np.nan  # its neighbours take the centre's height, as hillshade does
    level1 = np.ascontiguousarray(0.25 * (z[0:300:2, 0:300:2] + z[1:301:2, 0:300:2] + z[0:300:2, 1:301:2]
                                          + z[1:301:2, 1:301:2]), dtype=np.float32)
    col, row, origin, step = frame_map(half=150, extent=2000.0)
    camera, options = objects(azimuth=20.0, reach=1400.0, lod_pixels=6.0, image_width=360, image_height=240)  # level 1 from 1133 m
    assert _core.levels_of_detail(camera=camera, options=options) == 2
    levels = dict(camera=camera, options=options, origins=[(0, 0), (0, 0)], frame_shape=(n, n))
    shade = [_core.hillshade(grid, **{k: v * (1 << level) if k.startswith("d") else v for k, v in LIGHT.items()})
             for level, grid in enumerate((z, level1))]
    given = _core.render([z, level1], shade, col, row, origin, step, **levels)
    computed = _core.render([z, level1], None, col, row, origin, step, shade_light=LIGHT, **levels)
    assert (given["classes"] > 0).mean() > 0.2 and (given["classes"] == _core.GAP_CLASS).any()
    far = given["distance"] > 1134.0  # read from level 1
    assert far.sum() > 100 and len(np.unique(given["view"][far] // 16)) >= 4  # in view, in four shades or more
    for name in ("view", "classes", "distance", "mask", "skyline"):
        np.testing.assert_array_equal(computed[name], given[name], err_msg=name)
