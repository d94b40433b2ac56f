"""bench.metrics on tiny hand-made renders, with values worked out by hand."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from bench import metrics

NAN = np.nan


def render(skyline, classes=None, distance=None, view=None, height=3):
    """A RenderResult-like object holding only what the metrics read."""
    as_array = lambda a, dtype: None if a is None else np.array(a, dtype=dtype)
    return SimpleNamespace(skyline=np.array(skyline, dtype=np.float64), classes=as_array(classes, np.uint8),
                           distance=as_array(distance, np.float32), view=as_array(view, np.uint8),
                           camera=SimpleNamespace(image_height=height))


def test_skyline_error_counts_columns_where_either_has_terrain():
    reference = render([3.0, 1.0, 0.5, 3.0])
    result = render([3.0, 1.5, 0.5, 2.0])
    rms, worst = metrics.skyline_error(result, reference)
    # column 0 is sky in both; the others differ by 0.5, 0 and 1 px
    assert rms == pytest.approx(math.sqrt((0.25 + 0.0 + 1.0) / 3.0), rel=1e-15)
    assert worst == 1.0


def test_skyline_error_of_identical_and_of_all_sky():
    reference = render([0.25, 2.0, 3.0])
    assert metrics.skyline_error(reference, reference) == (0.0, 0.0)
    sky = render([3.0, 3.0, 3.0])
    assert metrics.skyline_error(sky, sky) == (0.0, 0.0)


def test_skyline_error_refuses_other_cameras():
    with pytest.raises(ValueError):
        metrics.skyline_error(render([1.0, 2.0]), render([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError):
        metrics.skyline_error(render([1.0, 2.0], height=4), render([1.0, 2.0]))


def test_class_change_fraction_over_the_union_of_ground():
    reference = render([0, 0, 0], classes=[[0, 0, 1], [2, 3, 4]])
    result = render([0, 0, 0], classes=[[0, 5, 1], [2, 2, 0]])
    # union of ground: (0,1) (0,2) (1,0) (1,1) (1,2); changed: (0,1) sky->5, (1,1) 3->2, (1,2) 4->sky
    assert metrics.class_change_fraction(result, reference) == 3 / 5
    assert metrics.class_change_fraction(reference, reference) == 0.0
    # a gap (class 255) is ground of its own class: 255 -> 255 keeps, 255 -> 4 changes
    gaps = render([0, 0], classes=[[255, 255, 0]])
    assert metrics.class_change_fraction(render([0, 0], classes=[[255, 4, 0]]), gaps) == 1 / 2
    sky = render([3, 3, 3], classes=[[0, 0, 0]])
    assert metrics.class_change_fraction(sky, sky) == 0.0


def test_class_change_fraction_derives_classes_from_the_view():
    # view 16 s + d: class d + 1 on ground (s > 0), 0 on the sky
    reference = render([0, 0], classes=[[0, 2, 16]])
    result = render([0, 0], view=[[5, 16 * 3 + 1, 16 * 9 + 14]])
    assert metrics.class_change_fraction(result, reference) == 1 / 2


def test_distance_relative_error_over_ground_in_both():
    reference = render([0, 0, 0], distance=[[NAN, 100, 200], [400, 50, 10]])
    result = render([0, 0, 0], distance=[[10, 110, 200], [NAN, 60, 11]])
    median, p95 = metrics.distance_relative_error(result, reference)
    # relative errors 0.1, 0, 0.2, 0.1: sorted 0, 0.1, 0.1, 0.2; p95 at rank 2.85
    assert median == pytest.approx(0.1, rel=1e-12)
    assert p95 == pytest.approx(0.1 + 0.85 * 0.1, rel=1e-12)


def test_distance_relative_error_without_common_ground_is_nan():
    reference = render([0, 0], distance=[[NAN, 5.0]])
    result = render([0, 0], distance=[[7.0, NAN]])
    assert all(math.isnan(v) for v in metrics.distance_relative_error(result, reference))


def test_shade_change_fraction_over_ground_in_both():
    reference = render([0, 0, 0], view=[[0, 16 * 3 + 1, 16 * 5 + 2], [16 * 1, 16 * 15 + 15, 3]])
    result = render([0, 0, 0], view=[[16 * 2, 16 * 3 + 4, 16 * 4 + 2], [16 * 1 + 3, 16 * 14 + 15, 16 * 2]])
    # ground in both: (0,1) 3=3, (0,2) 5->4, (1,0) 1=1, (1,1) 15->14; distance classes do not matter
    assert metrics.shade_change_fraction(result, reference) == 2 / 4


def test_shade_change_against_pixel_means_takes_each_blocks_mean_over_ground_blocks():
    # 1 x 3 pixels against 2 x 6 supersampled ones (factor 2); a view value is 16 s + d.
    result = render([0.0] * 3, view=[[16 * 3 + 1, 16 * 5, 16 * 2 + 7]], height=1)
    fine = render([0.0] * 6, view=[[16 * 3, 16 * 4, 16 * 5, 16 * 6, 16 * 2, 0],
                                   [16 * 3, 16 * 3, 16 * 5, 16 * 5, 16 * 2, 16 * 2]], height=2)
    # block 0: shades 3, 4, 3, 3, mean 3.25 -> 3, as the result's 3 (its distance class apart): unchanged;
    # block 1: 5, 6, 5, 5, mean 5.25 -> 5, as the result's: unchanged; block 2 holds a sky pixel (0): not counted
    assert metrics.shade_change_against_pixel_means(result, fine, 2) == 0.0
    changed = render([0.0] * 3, view=[[16 * 4, 16 * 6, 16 * 2]], height=1)
    # against 3 and 5: both counted pixels differ
    assert metrics.shade_change_against_pixel_means(changed, fine, 2) == 1.0
    half_up = render([0.0] * 6, view=[[16 * 3, 16 * 4, 16 * 5, 16 * 6, 16 * 2, 16],
                                      [16 * 3, 16 * 4, 16 * 5, 16 * 6, 16 * 2, 16]], height=2)
    # means 3.5, 5.5 and 1.5 lie halfway: both neighbouring classes match them (4 and 3, 6 and 5, 2)
    assert metrics.shade_change_against_pixel_means(changed, half_up, 2) == 0.0
    assert metrics.shade_change_against_pixel_means(result, half_up, 2) == 0.0
    far = render([0.0] * 3, view=[[16 * 5, 16 * 7, 16 * 2]], height=1)  # 1.5 from 3.5 and 5.5: both differ
    assert metrics.shade_change_against_pixel_means(far, half_up, 2) == pytest.approx(2.0 / 3.0)
    with pytest.raises(ValueError):
        metrics.shade_change_against_pixel_means(result, fine, 3)


def test_all_metrics_names_every_metric_and_marks_missing_images():
    reference = render([1.0, 3.0], classes=[[0, 1]], distance=[[NAN, 100]], view=[[0, 17]])
    result = render([2.0, 3.0], classes=[[0, 1]], distance=[[NAN, 150]], view=[[0, 33]])
    values = metrics.all_metrics(result, reference)
    assert values == {"skyline_rms_px": 1.0, "skyline_max_px": 1.0, "class_change": 0.0,
                      "distance_rel_median": 0.5, "distance_rel_p95": 0.5, "shade_change": 1.0}
    partial = metrics.all_metrics(render([1.0, 3.0]), render([1.0, 3.0]))
    assert partial["skyline_rms_px"] == 0.0
    assert all(math.isnan(partial[k]) for k in ("class_change", "distance_rel_median", "shade_change"))
