"""Terrain change on the synthetic ridge: a mound added in front of it, a pit cut into its crest.

What each pixel of a distance raster shows is placed back on the ground with the
camera (RenderCamera.point_at); the changed pixels must be exactly those that
show the mound (in the proposed view) or the pit's removed ground (in the
existing view), but for the fringe where the change of height is under 0.5 m.
"""
import math

import numpy as np
import pytest

from perspective_relief import raster_io, terrain_change
from perspective_relief.camera_metadata import RenderCamera
from tests.overlay import scene

WIDTH = 600
FRINGE_M = 0.5


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    folder = tmp_path_factory.mktemp("terrain_change")
    out = {}
    for name, heights in (("existing", scene.ridge_heights()), ("mound", scene.with_mound()),
                          ("pit", scene.with_pit())):
        dem = scene.write(folder / f"{name}.tif", heights)
        distance, _ = scene.render(dem, folder, name, image_width=WIDTH)
        camera = RenderCamera.from_raster(distance)
        out[name] = (camera, raster_io.read_window(str(distance), 1, raster_io.Window(
            0, 0, camera.image_width, camera.image_height)))
    return out


def change_seen(camera, distance, change):
    """The change of height (m) under what each terrain pixel shows, bilinear on the DEM grid as the
    renderer reads it (0 for sky). `change` is the proposed minus the existing DEM."""
    rows, cols = np.indices(distance.shape)
    x, y, _ = camera.point_at(cols + 0.5, rows + 0.5, distance)
    ground = np.isfinite(distance)
    u = (np.where(ground, x, scene.WEST) - scene.WEST) / scene.CELL - 0.5
    v = (scene.NORTH - np.where(ground, y, scene.NORTH)) / scene.CELL - 0.5
    i = np.clip(np.floor(u).astype(int), 0, scene.COLS - 2)
    j = np.clip(np.floor(v).astype(int), 0, scene.ROWS - 2)
    fu, fv = np.clip(u - i, 0, 1), np.clip(v - j, 0, 1)
    value = ((1 - fu) * (1 - fv) * change[j, i] + fu * (1 - fv) * change[j, i + 1] + (1 - fu) * fv * change[j + 1, i]
             + fu * fv * change[j + 1, i + 1])
    return np.where(ground, np.abs(value), 0.0)


def test_the_same_terrain_shows_no_change(renders):
    camera, existing = renders["existing"]
    classes = terrain_change.classify(existing, existing.copy())
    assert classes.dtype == np.uint8 and not classes.any()
    summary = terrain_change.summarise(camera, existing, existing, classes)
    assert summary.changed_pixels == 0 and summary.changed_solid_angle_deg2 == 0.0
    assert summary.skyline_columns_moved == 0 and summary.skyline_max_rise_deg == summary.skyline_max_fall_deg == 0


def test_a_mound_changes_exactly_where_it_shows(renders):
    camera, existing = renders["existing"]
    camera_p, proposed = renders["mound"]
    assert camera.differences(camera_p) == []
    classes = terrain_change.classify(existing, proposed)
    lift = change_seen(camera, proposed, scene.with_mound() - scene.ridge_heights())
    shows = lift > FRINGE_M
    outside = lift == 0.0
    assert shows.sum() > 500
    assert (classes[shows] != 0).all()
    assert (classes[outside] == 0).all()
    assert set(np.unique(classes[shows])) == {terrain_change.NEARER, terrain_change.SKY_HIDDEN}
    # the sky it hides: above the ridge's skyline
    assert ((classes == terrain_change.SKY_HIDDEN)[shows] == ~np.isfinite(existing)[shows]).all()
    summary = terrain_change.summarise(camera, existing, proposed, classes)
    assert summary.changed_pixels == int((classes > 0).sum())
    assert summary.changed_share == pytest.approx(summary.changed_pixels / classes.size)
    # near the principal point a pixel subtends about (p / f)^2 steradians
    pixel = math.degrees(camera.pixel_mm / camera.focal_length) ** 2
    assert summary.changed_solid_angle_deg2 == pytest.approx(summary.changed_pixels * pixel, rel=0.01)
    # the skyline rises over the mound's top by the angle between it and the crest behind
    d_top = math.hypot(*camera.to_frame(*scene.MOUND_CENTRE))
    top = math.degrees(math.atan2(scene.PLAIN + scene.MOUND_HEIGHT - camera.eye_elevation - camera.drop(d_top),
                                  d_top))
    d_crest = scene.crest_on_azimuth(camera, 0.7)
    crest = math.degrees(math.atan2(scene.PLAIN + scene.RIDGE_HEIGHT - camera.eye_elevation
                                    - camera.drop(d_crest), d_crest))
    step = math.degrees(camera.pixel_angle)
    assert summary.skyline_max_rise_deg == pytest.approx(top - crest, abs=1.5 * step)
    assert summary.skyline_max_fall_deg == 0.0
    assert summary.skyline_columns_moved == int((classes == terrain_change.SKY_HIDDEN).any(axis=0).sum())


def test_a_pit_changes_exactly_where_it_opens(renders):
    camera, existing = renders["existing"]
    _, proposed = renders["pit"]
    classes = terrain_change.classify(existing, proposed)
    cut = change_seen(camera, existing, scene.ridge_heights() - scene.with_pit())
    opens = cut > FRINGE_M
    outside = cut == 0.0
    assert opens.sum() > 200
    assert (classes[opens] != 0).all()
    assert (classes[outside] == 0).all()
    assert set(np.unique(classes[opens])) == {terrain_change.FARTHER, terrain_change.SKY_OPENED}
    assert ((classes == terrain_change.SKY_OPENED)[opens] == ~np.isfinite(proposed)[opens]).all()
    summary = terrain_change.summarise(camera, existing, proposed, classes)
    assert summary.skyline_max_rise_deg == 0.0 and summary.skyline_max_fall_deg > 0.1
    assert summary.skyline_columns_moved == int((classes == terrain_change.SKY_OPENED).any(axis=0).sum())


def test_tolerance_in_metres_and_relative():
    existing = np.array([[1000.0, 1000.0, 10000.0, 10000.0, np.nan]])
    proposed = np.array([[1000.9, 998.0, 10009.0, 10011.0, np.nan]])
    assert terrain_change.classify(existing, proposed, 1.0, 0.001).tolist() == [[0, 1, 0, 2, 0]]
    assert terrain_change.classify(existing, proposed, 0.5, 0.0).tolist() == [[2, 1, 2, 2, 0]]


def test_distances_placed_apart_on_unchanged_ground_are_told_unchanged_by_the_dems(renders):
    """Two renders place the same ground a few metres apart behind a crest that a change moved (up to
    0.3 % of the distance measured on a quarry over Lefka Ori): by the distances alone such pixels count
    as changed; on_changed_ground reads both DEMs under both ground points, the same terrain, and tells
    them unchanged."""
    camera, existing = renders["existing"]
    apart = existing * np.float32(1.003)
    classes = terrain_change.classify(existing, apart)
    assert (classes == terrain_change.FARTHER).sum() > 1000
    told, checked = terrain_change.on_changed_ground(classes, camera, camera, existing, apart)
    assert checked and not told.any()


@pytest.mark.parametrize("name, kept, sign", [("mound", "lift", terrain_change.NEARER),
                                              ("pit", "cut", terrain_change.FARTHER)])
def test_the_dems_keep_every_pixel_that_shows_a_change_and_its_sign(renders, name, kept, sign):
    """On the mound and the pit, the pixels that show the change (its height over 0.5 m under their
    ground) stay changed with the DEMs read, those on ground no change touched stay unchanged, and a
    mound's ground pixels are all new terrain in front, a pit's all terrain removed."""
    camera, existing = renders["existing"]
    camera_p, proposed = renders[name]
    heights = scene.with_mound() if name == "mound" else scene.with_pit()
    shown = (change_seen(camera, proposed, heights - scene.ridge_heights()) if kept == "lift"
             else change_seen(camera, existing, scene.ridge_heights() - heights))
    classes = terrain_change.classify(existing, proposed)
    told, checked = terrain_change.on_changed_ground(classes, camera, camera_p, existing, proposed)
    assert checked
    assert (told[shown > FRINGE_M] != 0).all() and (told[shown == 0.0] == 0).all()
    ground = np.isfinite(existing) & np.isfinite(proposed) & (told != 0)
    assert ground.sum() > 100 and set(np.unique(told[ground])) == {sign}


def test_a_change_looked_on_over_more_cells_than_one_window_reads_is_read_by_blocks_alike(renders, monkeypatch):
    """Where one window over the points would hold more than HEIGHT_CHECK_CELLS cells, the DEMs are read
    by the blocks that hold points: the same classes, bit for bit, as from one window."""
    camera, existing = renders["existing"]
    cases = [(camera, existing * np.float32(1.003))] + [renders[name] for name in ("mound", "pit")]
    whole = []
    for camera_p, proposed in cases:
        classes = terrain_change.classify(existing, proposed)
        told, checked = terrain_change.on_changed_ground(classes, camera, camera_p, existing, proposed)
        assert checked and (classes != 0).sum() > 100
        whole.append((classes, told))
    assert (whole[0][1] != whole[0][0]).sum() > 1000  # the ground placed apart, told unchanged
    monkeypatch.setattr(terrain_change, "HEIGHT_CHECK_CELLS", 100)
    for (camera_p, proposed), (classes, told) in zip(cases, whole):
        by_blocks, checked = terrain_change.on_changed_ground(classes, camera, camera_p, existing, proposed)
        assert checked and np.array_equal(by_blocks, told)


def test_a_change_looked_on_over_more_blocks_than_compare_reads_keeps_the_distances(renders, monkeypatch):
    camera, existing = renders["existing"]
    apart = existing * np.float32(1.003)
    classes = terrain_change.classify(existing, apart)
    monkeypatch.setattr(terrain_change, "HEIGHT_CHECK_CELLS", 100)
    monkeypatch.setattr(terrain_change, "HEIGHT_CHECK_BLOCKS", 0)
    told, checked = terrain_change.on_changed_ground(classes, camera, camera, existing, apart)
    assert not checked and np.array_equal(told, classes)
