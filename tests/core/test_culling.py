"""Leaving unread the far terrain a DEM's maxima prove hidden (culling.py, render(dem_maxima=)).

Hand-computed pieces of the proof, then an analytic terrain (a plain behind a near wall, a far massif
the wall hides, a far peak that rises above it, nodata behind the wall and in view), a 360 degree
panorama, and Lefka Ori at 10 m (skipped when ../shared is absent). A render given the maxima must
give the view of a full read bit for bit: the proof leaves unread only what no pixel can show.
"""
import math

import numpy as np
import pytest
from osgeo import gdal

from perspective_relief import api, culling
from tests.core.test_lod_read import VIEW, fine_dems  # noqa: F401 - the fixture
from tests.rasters import write_geotiff

EPSG = 32635
CELL = 10.0
SIZE = 3000                      # cells a side: 30 km
WEST, NORTH = 400000.0, 4_000_000.0
OBSERVER = (WEST + 0.5 * SIZE * CELL, NORTH - 0.9 * SIZE * CELL)  # 3 km from the south edge, looking north
TILES = ["TILED=YES", "BLOCKXSIZE=256", "BLOCKYSIZE=256"]
FIELDS = ("view", "distance", "classes", "mask", "skyline")


def _terrain(nodata_behind=False, nodata_in_view=False):
    """Heights (m) on the SIZE x SIZE grid, north up: a gentle plain with ripples; a wall 2 km north of
    the observer, 400 m high, across the whole view; a massif of 1200 m 12 km north of the observer,
    below the wall's tangent; a peak of 3000 m 14 km north-north-east, above it. Optionally nodata
    (-9999) behind the wall and in the far peak's flank, which is in view."""
    rows, cols = np.mgrid[0:SIZE, 0:SIZE]
    x = WEST + (cols + 0.5) * CELL - OBSERVER[0]
    y = NORTH - (rows + 0.5) * CELL - OBSERVER[1]
    z = 50.0 + 8.0 * np.sin(x / 170.0) * np.cos(y / 230.0)
    z += 400.0 * np.exp(-((y - 2000.0) / 120.0) ** 2)
    z += 1200.0 * np.exp(-(((x - 0.0) / 2500.0) ** 2 + ((y - 12000.0) / 1500.0) ** 2))
    z += 3000.0 * np.exp(-(((x - 4500.0) / 600.0) ** 2 + ((y - 14000.0) / 600.0) ** 2))
    z = z.astype(np.float32)
    if nodata_behind:
        z[(np.abs(x + 1500.0) < 200.0) & (np.abs(y - 8000.0) < 200.0)] = -9999.0
    if nodata_in_view:
        z[(np.abs(x - 4300.0) < 60.0) & (np.abs(y - 13600.0) < 60.0)] = -9999.0
    return z


def _dem(folder, name="dem.tif", **kwargs):
    return str(write_geotiff(folder / name, _terrain(**kwargs), (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG,
                             nodata=-9999.0, options=TILES))


VIEW_NORTH = dict(observer=OBSERVER, azimuth=0.0, max_distance=25000.0, image_width=600, observer_height=2.0)


def _same(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert np.array_equal(x, y, equal_nan=True), (name, int(np.sum(~((x == y) | (np.isnan(x) & np.isnan(y)))
                                                                          if x.dtype.kind == "f" else x != y)))


# ---------------------------------------------------------------- hand-computed


def test_block_maxima_are_the_highest_cell_nan_with_nodata_and_partial_blocks_their_cells():
    values = np.arange(10 * 12, dtype=np.float32).reshape(10, 12)
    values[1, 1] = np.nan
    out = culling._block_maxima(values, 8)
    # Blocks of 8: rows 0-7 and 8-9, columns 0-7 and 8-11.
    assert out.shape == (2, 2)
    assert np.isnan(out[0, 0])                  # holds the NaN
    assert out[0, 1] == values[7, 11] == 95.0   # the partial column of blocks: its 8 x 4 cells
    assert out[1, 0] == values[9, 7] == 115.0
    assert out[1, 1] == values[9, 11] == 119.0


def test_the_highest_tangent_a_block_can_be_seen_at():
    eye, drop = 100.0, (1.0 - 0.13) / (2.0 * 6371008.8)
    # Above the eye: the tangent falls with distance, so the nearest point counts: (500 - 100) / 2000 - drop 2000.
    assert culling._seen(500.0, 2000.0, 3000.0, eye, drop) == pytest.approx(0.2 - drop * 2000.0, rel=1e-12)
    # Below the eye: a / d - drop d rises to its peak at d = sqrt(-a / drop), 38.3 km here, then falls.
    a = 0.0 - eye
    peak = math.sqrt(-a / drop)
    assert 30000.0 < peak < 40000.0
    assert culling._seen(0.0, 1000.0, 60000.0, eye, drop) == pytest.approx(-2.0 * math.sqrt(-a * drop), rel=1e-12)
    # ... or at the farther end of a range short of it, the nearer end of one past it.
    assert culling._seen(0.0, 100.0, 200.0, eye, drop) == pytest.approx(a / 200.0 - drop * 200.0, rel=1e-12)
    assert culling._seen(0.0, 50000.0, 60000.0, eye, drop) == pytest.approx(a / 50000.0 - drop * 50000.0, rel=1e-12)
    # Without curvature the tangent of ground below the eye rises toward 0 with distance: the farther end.
    assert culling._seen(0.0, 100.0, 200.0, eye, 0.0) == pytest.approx(-0.5)
    # A block round the eye (near distance 0) may be seen at any tangent if it rises above the eye, and
    # at most at its farther end's if it does not.
    assert culling._seen(200.0, 0.0, 200.0, eye, drop) == math.inf
    assert culling._seen(0.0, 0.0, 200.0, eye, drop) == pytest.approx(a / 200.0 - drop * 200.0, rel=1e-12)


def test_the_range_minimum_is_the_minimum_of_each_range_and_inf_where_empty():
    values = np.array([5.0, 3.0, 8.0, -1.0, 7.0, 2.0, 9.0])
    query = culling._range_minimum(values)
    i0, i1 = np.array([0, 1, 2, 4, 3, 6, 5]), np.array([7, 3, 3, 7, 3, 7, 5])
    want = [values[a:b].min() if b > a else np.inf for a, b in zip(i0, i1)]
    assert query(i0, i1).tolist() == want


def test_a_level_read_is_checked_under_the_maxima_of_its_blocks_and_their_neighbours():
    from perspective_relief import levels, raster_io

    # Level 1 (2 x 2 cells a node) over pooled blocks of 32 cells, 16 nodes each: 4 x 4 blocks from block (0, 0).
    top = np.full((4, 4), 100.0, dtype=np.float32)
    top[0, 3] = np.nan                      # a block with nodata bounds nothing
    pooled = culling._Pooled(32, 0, 0, top, *(np.zeros((4, 4)),) * 4)
    level = levels.LevelWindow(1, raster_io.Window(32, 32, 64, 64), (16, 16), (32, 32), 0.0, 1.0)
    grid = np.full((32, 32), 99.0, dtype=np.float32)  # nodes of blocks (1, 1) to (2, 2)
    assert culling._under_maxima(grid, level, pooled)
    grid[5, 5] = 100.0 + 1e-5                # float32 rounding of a mean: within
    assert culling._under_maxima(grid, level, pooled)
    grid[5, 5] = 100.5                       # above every maximum round it: an overview that overshoots
    assert not culling._under_maxima(grid, level, pooled)
    grid[5, 5] = np.nan                      # nodata is no height
    assert culling._under_maxima(grid, level, pooled)
    top[1, 1] = 200.0                        # a higher neighbour's maximum bounds the block next to it
    grid[20, 20] = 150.0                     # block (2, 2), next to (1, 1)
    assert culling._under_maxima(grid, level, pooled)


# ---------------------------------------------------------------- analytic terrain


@pytest.fixture(scope="module")
def walled(tmp_path_factory):
    folder = tmp_path_factory.mktemp("walled")
    dem = _dem(folder)
    maxima = api.build_maxima(dem, str(folder / "dem_maxima.tif"))
    return folder, dem, maxima


def test_the_far_terrain_behind_the_wall_is_left_unread_and_the_view_is_the_full_reads(walled):
    folder, dem, maxima = walled
    full = api.render(dem, **VIEW_NORTH)
    culled = api.render(dem, dem_maxima=maxima, **VIEW_NORTH)
    assert full.read_levels and len(full.read_levels) >= 2  # read by levels of detail: the maxima serve
    _same(culled, full)
    assert culled.cells_read < 0.6 * full.cells_read, (culled.cells_read, full.cells_read)
    assert "DEM_MAXIMA: " in culled.metadata["DEM_READ"] and "proved hidden" in culled.metadata["DEM_READ"]
    # The far peak rises above the wall and shows, at about 14.7 km; the massif behind the wall does not.
    assert np.nanmax(culled.distance) > 13000.0
    assert maxima in culled.inputs  # no output may be written over it


def test_nodata_behind_the_wall_and_in_view_gives_the_full_reads_view(tmp_path, monkeypatch):
    dem = _dem(tmp_path, nodata_behind=True, nodata_in_view=True)
    maxima = api.build_maxima(dem, str(tmp_path / "maxima.tif"))
    full = api.render(dem, **VIEW_NORTH)
    unseen = culling._nodata_unseen
    asked = []
    monkeypatch.setattr(culling, "_nodata_unseen", lambda *args: asked.append(unseen(*args)) or asked[-1])
    culled = api.render(dem, dem_maxima=maxima, **VIEW_NORTH)
    # The nodata behind the wall could hide the far peak's height from the columns over it: the gap rule's
    # height is settled on the levels read (settle), the units above it read.
    assert asked == [False]
    assert (full.mask == 0).any()  # the nodata in view hides some of the peak: gaps
    _same(culled, full)
    assert culled.cells_read < full.cells_read


def test_a_hillshade_given_is_left_unread_where_the_dem_is_and_the_view_is_the_full_reads(walled, monkeypatch):
    """A hillshade raster on the DEM's grid is read but for its pieces wholly inside the units the maxima
    left unread, and the view is the full read's, bit for bit. Random brightness, so that a pixel
    shading from a node not read would show; in tiles of 96 cells, so that its pieces straddle the DEM's
    units (tiles of 256)."""
    folder, dem, maxima = walled
    rng = np.random.default_rng(11)
    shade = str(write_geotiff(folder / "shade.tif", rng.uniform(1.0, 255.0, (SIZE, SIZE)).astype(np.float32),
                              (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG,
                              options=["TILED=YES", "BLOCKXSIZE=96", "BLOCKYSIZE=96"]))
    chosen = []
    shown = culling.units_shown
    monkeypatch.setattr(culling, "units_shown", lambda *args: chosen.append(shown(*args)) or chosen[-1])
    full = api.render(dem, hillshade=shade, **VIEW_NORTH)
    culled = api.render(dem, dem_maxima=maxima, hillshade=shade, **VIEW_NORTH)
    assert len(chosen) == 1 and "proved hidden" in culled.metadata["DEM_READ"]
    read = sum(whole.cells if units is None else sum((u[1] - u[0]) * (u[3] - u[2]) for u in units)
               for units, whole in zip(chosen[0], culled.read_levels))  # a level whole (None): at most its grid
    assert read < 0.7 * sum(level.cells for level in culled.read_levels), read
    _same(culled, full)
    assert not np.array_equal(full.view, api.render(dem, **VIEW_NORTH).view)  # the hillshade shows


def test_steps_longer_than_the_proof_allows_read_every_cell(walled):
    """Steps of more than MAX_STEP_NODES nodes could fill a shown pixel from a sample the proof did not
    cover: every cell is read then, and DEM_READ says why."""
    folder, dem, maxima = walled
    kwargs = dict(VIEW_NORTH, sampling={"max_step_cells": culling.MAX_STEP_NODES + 1.0})
    culled, full = api.render(dem, dem_maxima=maxima, **kwargs), api.render(dem, **kwargs)
    assert culled.cells_read == full.cells_read
    assert "DEM_MAXIMA: every cell read: the sampling's steps reach 5 cells (max_step_cells, SAMPLING_MAX_STEP), " \
           "longer than the 4 that the proof allows" in culled.metadata["DEM_READ"], culled.metadata["DEM_READ"]
    _same(culled, full)
    at_bound = dict(kwargs, sampling={"max_step_cells": float(culling.MAX_STEP_NODES)})
    bounded = api.render(dem, dem_maxima=maxima, **at_bound)
    assert "proved hidden" in bounded.metadata["DEM_READ"]
    _same(bounded, api.render(dem, **at_bound))


def test_a_panorama_and_other_sampling_give_the_full_reads_view(walled):
    folder, dem, maxima = walled
    for extra in (dict(projection="cylindrical", horizontal_fov=360.0, image_width=1200, read="levels"),
                  dict(azimuth=20.0, sampling={"lod_pixels": 2.0}),
                  dict(azimuth=340.0, curvature=False, observer_height=40.0)):
        kwargs = dict(VIEW_NORTH, **extra)
        culled, full = api.render(dem, dem_maxima=maxima, **kwargs), api.render(dem, **kwargs)
        _same(culled, full)
        assert "proved hidden" in culled.metadata["DEM_READ"] and culled.cells_read < full.cells_read, extra


def test_relief_that_calls_for_lower_lod_pixels_is_measured_on_every_cell(tmp_path):
    # Rough terrain (15 m of noise a cell): the relief of the levels read lowers lod_pixels. That is decided
    # on every cell, as a full read decides it, since the hidden terrain's relief counts there too.
    rough = _terrain() + np.random.default_rng(1).normal(0.0, 15.0, (SIZE, SIZE)).astype(np.float32)
    dem = str(write_geotiff(tmp_path / "rough.tif", rough, (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG,
                            nodata=-9999.0, options=TILES))
    maxima = api.build_maxima(dem, str(tmp_path / "maxima.tif"))
    full = api.render(dem, **VIEW_NORTH)
    culled = api.render(dem, dem_maxima=maxima, **VIEW_NORTH)
    assert "lod_pixels" in full.relief_note  # lowered
    # (Lowered, the core reads one level out to the reach here: one window, which the maxima do not serve.)
    assert "; DEM_MAXIMA: every cell read: " in culled.metadata["DEM_READ"], culled.metadata["DEM_READ"]
    _same(culled, full)
    # Without the relief rule the far terrain behind the wall is left unread, the view still the full read's.
    kwargs = dict(VIEW_NORTH, sampling={"lod_relief": False})
    culled = api.render(dem, dem_maxima=maxima, **kwargs)
    assert "proved hidden" in culled.metadata["DEM_READ"]
    _same(culled, api.render(dem, **kwargs))


def test_a_culled_read_whose_relief_calls_for_lowering_is_read_again_whole(walled, monkeypatch):
    # The relief measured on the culled read's levels (here made to call for a lower lod_pixels) is not
    # the full read's: the levels are read again whole, and the relief decided on them, as a full read does.
    from perspective_relief import levels

    folder, dem, maxima = walled
    measured = levels.plan_reliefs
    calls = []

    def rough_when_culled(plan, grids):
        calls.append(1)
        return [100.0] * (len(plan.levels) - 1) if len(calls) == 1 else measured(plan, grids)

    reads = []
    read_culled = culling.read_culled
    monkeypatch.setattr(culling, "read_culled", lambda *args, **kwargs: reads.append(1) or read_culled(*args, **kwargs))
    monkeypatch.setattr(levels, "plan_reliefs", rough_when_culled)
    culled = api.render(dem, dem_maxima=maxima, **VIEW_NORTH)
    monkeypatch.setattr(levels, "plan_reliefs", measured)
    assert len(reads) == 1 and len(calls) == 2  # one culled read, its relief, then the whole read's
    assert culled.metadata["DEM_READ"].endswith("; DEM_MAXIMA: every cell read: the relief of the cells read called "
                                                "for a lower lod_pixels, which is decided on every cell")
    _same(culled, api.render(dem, **VIEW_NORTH))


def test_a_view_read_in_one_window_says_the_maxima_went_unused(walled):
    folder, dem, maxima = walled
    result = api.render(dem, dem_maxima=maxima, **dict(VIEW_NORTH, read="wedge"))
    assert result.metadata["DEM_READ"].endswith("; DEM_MAXIMA: every cell read: the view is read in one window (as "
                                                "read='wedge' asks), and the maxima serve only views whose levels of "
                                                "detail are read apart")


# ---------------------------------------------------------------- refusals


def test_maxima_not_of_this_dem_are_refused_naming_dem_maxima(walled, tmp_path):
    folder, dem, maxima = walled
    other = write_geotiff(tmp_path / "changed.tif", _terrain() + np.float32(1.0), (WEST, CELL, 0.0, NORTH, 0.0, -CELL),
                          EPSG, nodata=-9999.0, options=TILES)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*does not hold this DEM's maxima.*another DEM on "
                                                 r"the same grid, or the DEM has changed since; build it from this DEM"):
        api.render(str(other), dem_maxima=maxima, **VIEW_NORTH)
    smaller = write_geotiff(tmp_path / "smaller.tif", _terrain()[1000:], (WEST, CELL, 0.0, NORTH - 1000 * CELL, 0.0, -CELL), EPSG,
                            nodata=-9999.0, options=TILES)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*was built from a DEM of another size or grid "
                                                 r"\(dem_size 3000 x 3000, this DEM's 3000 x 2000\); build it from"):
        api.render(str(smaller), dem_maxima=maxima, **VIEW_NORTH)
    shifted = write_geotiff(tmp_path / "shifted.tif", _terrain(), (WEST, CELL, 0.0, NORTH + CELL, 0.0, -CELL), EPSG,
                            nodata=-9999.0, options=TILES)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*another size or grid \(dem_geotransform "):
        api.render(str(shifted), dem_maxima=maxima, **VIEW_NORTH)
    two = write_geotiff(tmp_path / "two_bands.tif", np.stack([_terrain(), _terrain()]),
                        (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG, nodata=-9999.0, options=TILES)
    band_one = api.build_maxima(str(two), str(tmp_path / "two_bands_maxima.tif"))
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*holds the maxima of band 1, not of band 2"):
        api.render(str(two), dem_band=2, dem_maxima=band_one, **VIEW_NORTH)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .* is the DEM itself, not its maxima; build them "):
        api.render(dem, dem_maxima=dem, **VIEW_NORTH)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .* is not a maxima file: it has no "
                                                 r"PERSPECTIVE_MAXIMA_BLOCK in its metadata; build it .*perspective:demmaxima"):
        api.render(dem, dem_maxima=str(other), **VIEW_NORTH)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*missing.tif is no file; check the path, or build the "):
        api.render(dem, dem_maxima=str(tmp_path / "missing.tif"), **VIEW_NORTH)


def test_maxima_older_than_the_dem_in_the_pieces_read_are_read_whole(tmp_path):
    # The DEM's far side lowered after its overviews were built: the overviews rise above the maxima built
    # from the DEM as it is now, where they are read; those levels are then read whole (the proof would
    # take the maxima as bounds the overviews break), and the view is the full read's.
    dem = _dem(tmp_path)
    dataset = gdal.Open(dem, gdal.GA_Update)
    dataset.BuildOverviews("AVERAGE", [2, 4])
    band = dataset.GetRasterBand(1)
    lowered = _terrain()
    lowered[:1500] -= np.float32(300.0)  # 12 km and more north of the observer
    band.WriteArray(lowered)
    dataset = band = None
    maxima = api.build_maxima(dem, str(tmp_path / "maxima.tif"))
    full = api.render(dem, **VIEW_NORTH)
    culled = api.render(dem, dem_maxima=maxima, **VIEW_NORTH)
    assert "level 1 read whole: its heights rise above the maxima" in culled.metadata["DEM_READ"], \
        culled.metadata["DEM_READ"]
    _same(culled, full)


def test_a_maxima_file_built_again_at_its_path_is_read_again(walled, tmp_path):
    # The maxima a render reads are held for the renders that follow; a file built again at the same path
    # (here the maxima of the DEM raised by 5 m) is read again.
    folder, dem, _ = walled
    path = str(tmp_path / "maxima.tif")
    api.build_maxima(dem, path)
    first = api.render(dem, dem_maxima=path, **VIEW_NORTH)
    assert "proved hidden" in first.metadata["DEM_READ"]
    raised = write_geotiff(tmp_path / "raised.tif", _terrain() + np.float32(5.0), (WEST, CELL, 0.0, NORTH, 0.0, -CELL),
                           EPSG, nodata=-9999.0, options=TILES)
    api.build_maxima(str(raised), path)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .*does not hold this DEM's maxima"):
        api.render(dem, dem_maxima=path, **VIEW_NORTH)
    again = api.render(str(raised), dem_maxima=path, **VIEW_NORTH)
    _same(again, api.render(str(raised), **VIEW_NORTH))
    assert np.array_equal(culling._held[path][1], gdal.Open(path).ReadAsArray(), equal_nan=True)


def test_the_near_skyline_takes_every_option_of_the_core():
    from perspective_relief import _core

    options = _core.Options(breaks=[float(k) for k in range(1, 16)])
    fields = {name for name in dir(options) if not name.startswith("_") and not callable(getattr(options, name))}
    assert set(api._OPTION_FIELDS) == fields


def test_building_maxima_never_writes_over_the_dem_and_a_cancel_leaves_nothing(walled, tmp_path):
    folder, dem, maxima = walled
    before = open(dem, "rb").read()
    with pytest.raises(api.ParameterError, match=r"^OUTPUT: .* is the DEM's own file; give another file"):
        api.build_maxima(dem, dem)
    assert open(dem, "rb").read() == before
    with pytest.raises(api.ParameterError, match=r"^DEM_BAND: the DEM has 1 band\(s\); give a band from 1 to 1"):
        api.build_maxima(dem, str(tmp_path / "band2.tif"), dem_band=2)
    with pytest.raises(api.ParameterError, match=r"^DEM: .* is a maxima file itself, not a DEM"):
        api.build_maxima(maxima, str(tmp_path / "maxima_of_maxima.tif"))
    # A mosaic one of whose tiles has gone: the DEM's read failure, named so.
    tile = write_geotiff(tmp_path / "tile.tif", _terrain()[:1500], (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG,
                         nodata=-9999.0)
    gone = write_geotiff(tmp_path / "gone.tif", _terrain()[1500:], (WEST, CELL, 0.0, NORTH - 1500 * CELL, 0.0, -CELL),
                         EPSG, nodata=-9999.0)
    mosaic = str(tmp_path / "mosaic.vrt")
    gdal.BuildVRT(mosaic, [str(tile), str(gone)]).FlushCache()
    gone.unlink()
    with pytest.raises(api.ParameterError, match=r"^DEM: "):
        api.build_maxima(mosaic, str(tmp_path / "mosaic_maxima.tif"))
    assert not (tmp_path / "mosaic_maxima.tif").exists()
    # A cancelled rebuild leaves the file that was there.
    kept = tmp_path / "kept.tif"
    api.build_maxima(dem, str(kept))
    stamp = kept.read_bytes()
    with pytest.raises(api.Cancelled):
        api.build_maxima(dem, str(kept), progress=lambda fraction: fraction < 0.5)
    assert kept.read_bytes() == stamp and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    target = tmp_path / "cancelled.tif"
    with pytest.raises(api.Cancelled):
        api.build_maxima(dem, str(target), progress=lambda fraction: fraction < 0.5)
    assert not target.exists()
    written = gdal.Open(maxima)
    assert (written.RasterXSize, written.RasterYSize) == (-(-SIZE // culling.MAXIMA_BLOCK),) * 2
    assert written.GetMetadataItem("PERSPECTIVE_MAXIMA_BLOCK") == str(culling.MAXIMA_BLOCK)
    # The highest height of the first block, from the DEM's own cells.
    cells = gdal.Open(dem).ReadAsArray(0, 0, culling.MAXIMA_BLOCK, culling.MAXIMA_BLOCK)
    assert written.ReadAsArray(0, 0, 1, 1)[0, 0] == cells.max()


# ---------------------------------------------------------------- a real DEM


def test_lefka_ori_at_10_m_gives_the_full_reads_view_from_the_cells_overviews_and_tiles(fine_dems, tmp_path):  # noqa: F811
    for kind in ("plain", "overviews", "mosaic"):
        maxima = api.build_maxima(fine_dems[kind], str(tmp_path / f"{kind}_maxima.tif"))
        for azimuth in (30.0, 200.0):
            kwargs = dict(VIEW, azimuth=azimuth)
            full = api.render(fine_dems[kind], **kwargs)
            culled = api.render(fine_dems[kind], dem_maxima=maxima, **kwargs)
            _same(culled, full)
            assert "DEM_MAXIMA: " in culled.metadata["DEM_READ"]
            assert culled.cells_read <= full.cells_read
            if azimuth == 200.0:  # from the summit over the south: the range beyond the near ridge hidden
                assert "proved hidden" in culled.metadata["DEM_READ"] and culled.cells_read < full.cells_read


def test_maxima_of_other_heights_away_from_the_blocks_checked_are_refused(walled, tmp_path):
    """A proposed terrain on the DEM's grid, a mound away from the twelve blocks the maxima are checked in:
    the maxima built from the DEM would prove the mound hidden and leave it out of the view. They are
    refused, by the files they were built from; the DEM's own maxima still serve it."""
    folder, dem, maxima = walled
    mound = _terrain()
    mound[300:340, 2300:2340] += np.float32(800.0)  # far out, off the diagonals
    proposed = write_geotiff(tmp_path / "proposed.tif", mound, (WEST, CELL, 0.0, NORTH, 0.0, -CELL), EPSG,
                             nodata=-9999.0, options=TILES)
    with pytest.raises(api.ParameterError, match=r"^DEM_MAXIMA: .* was built from .* as its files were then; this "
                                                 r"DEM's files are not those \(the DEM edited or replaced since, or "
                                                 r"another DEM on its grid"):
        api.render(str(proposed), dem_maxima=maxima, **VIEW_NORTH)
    assert "proved hidden" in api.render(dem, dem_maxima=maxima, **VIEW_NORTH).metadata["DEM_READ"]
