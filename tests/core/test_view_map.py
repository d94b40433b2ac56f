"""The view mapped back onto the DEM: ground points, horizon, footprint, and panoramas.

Hand-computed cases on a plane and a wall, a cone's silhouette, the real Lefka
Ori DEM (skipped when ../shared is absent), and GDAL's gdal_viewshed as a peer.
Tolerances are stated at each assertion.
"""
import math
import shutil
import subprocess

import numpy as np
import pyproj
import pytest
from osgeo import gdal

import perspective_relief as pr
from perspective_relief import view_map
from bench.peers import visible_on_window
from tests.rasters import write_geotiff

UTM = 32635
CELL = 20.0
ORIGIN = (500000.0, 3960000.0)
GEOD = pyproj.Geod(ellps="WGS84")
TO_LONLAT = pyproj.Transformer.from_crs(UTM, 4326, always_xy=True)


def grid_geotransform(cell=CELL):
    return (ORIGIN[0], cell, 0.0, ORIGIN[1], 0.0, -cell)


def node_xy(i, j, cell=CELL):
    """Map coordinates of the centre of cell (row i, column j)."""
    return ORIGIN[0] + (j + 0.5) * cell, ORIGIN[1] - (i + 0.5) * cell


@pytest.fixture(scope="module")
def plane(tmp_path_factory):
    heights = np.full((1001, 1001), 300.0, dtype=np.float32)  # 20 km square, flat
    return str(write_geotiff(tmp_path_factory.mktemp("plane") / "plane.tif", heights, grid_geotransform(), UTM))


@pytest.fixture(scope="module")
def wall(tmp_path_factory):
    """A plane at 300 m with a 40 m high wall 2 km north of the centre (rows 399-400)."""
    heights = np.full((1001, 1001), 300.0, dtype=np.float32)
    heights[399:401, :] = 340.0
    return str(write_geotiff(tmp_path_factory.mktemp("wall") / "wall.tif", heights, grid_geotransform(), UTM))


@pytest.fixture(scope="module")
def cone(tmp_path_factory):
    """A cone 400 m high, 1 km in radius, centred 3 km north of the observer's cell, on a plane at 0 m."""
    rows, cols = np.mgrid[0:1001, 0:1001]
    r = np.hypot(rows - 350.0, cols - 500.0) * CELL
    heights = np.clip(400.0 * (1.0 - r / 1000.0), 0.0, None).astype(np.float32)
    return str(write_geotiff(tmp_path_factory.mktemp("cone") / "cone.tif", heights, grid_geotransform(), UTM))


CENTRE = node_xy(500, 500)


def test_plane_ground_points_match_hand_computed_geodesics(plane):
    # Curvature off: a pixel row r below the horizon sees the plane at d = h / tan(depression), with
    # tan(depression) = (r + 0.5 - H/2) p cos(theta) / f, theta the column angle; the ground point lies
    # d along the geodesic at the column's azimuth.
    h = 10.0
    result = pr.render(plane, CENTRE, azimuth=30.0, observer_height=h, image_width=300, curvature=False,
                       outputs=("distance", "ground"), max_distance=9000.0)
    camera = result.camera
    lon0, lat0 = TO_LONLAT.transform(*CENTRE)
    checked = 0
    for row, col in [(140, 10), (150, 150), (170, 299), (199, 75), (120, 200)]:
        theta = math.atan((col + 0.5 - camera.image_width / 2) * camera.pixel_mm / camera.focal_length)
        depression = (row + 0.5 - camera.image_height / 2) * camera.pixel_mm * math.cos(theta) / camera.focal_length
        d = h / depression
        if d > 9000.0:
            continue
        azimuth = 30.0 + math.degrees(theta)
        lon, lat, _ = GEOD.fwd(lon0, lat0, azimuth, d)
        x, y, z = result.ground[:, row, col]
        glon, glat = TO_LONLAT.transform(x, y)
        _, _, apart = GEOD.inv(lon, lat, glon, glat)
        # Within 0.05 % of the distance: the core interpolates the distance linearly in the row
        # between samples a fraction of a pixel angle apart, and d = h / tan is not linear.
        assert apart <= 5e-4 * d + 0.01, (row, col, d, apart)
        assert z == pytest.approx(300.0, abs=1e-6)
        assert result.distance[row, col] == pytest.approx(d, rel=5e-4)
        checked += 1
    assert checked >= 4
    sky = ~np.isfinite(result.distance)
    assert np.all(np.isnan(result.ground[:, sky]))


def test_wall_horizon_elevation_follows_the_formula(wall):
    # The wall's top at 2 km (its near edge: row 400's centre lies 1990 m north, the bilinear top
    # runs from row 399 to 400) seen from an eye 1.5 m above 300 m:
    # tan(e) = (340 - 301.5 - (1 - k) d^2 / 2R) / d along the column's azimuth.
    k = 0.13
    result = pr.render(wall, CENTRE, azimuth=0.0, observer_height=1.5, image_width=240, refraction=k,
                       outputs=("distance", "horizon"), max_distance=5000.0)
    table = result.horizon
    lat = float(result.metadata["OBSERVER_LATITUDE"])
    radius = float(result.metadata["EARTH_RADIUS"])
    assert radius == pytest.approx(view_map_radius(lat), rel=1e-9)
    drop = (1 - k) * table["distance_m"] ** 2 / (2 * radius)
    expected = np.degrees(np.arctan((340.0 - 301.5 - drop) / table["distance_m"]))
    assert np.allclose(table["elevation_deg"], expected, atol=1e-6)  # the located crest is exact
    # The highest point of each column is the wall's near top edge, node row 400 (the bilinear
    # ramp from row 401 rises toward it, and beyond it the top is level, so its tangent falls).
    y_edge = node_xy(400, 0)[1]
    assert np.max(np.abs(table["y"] - y_edge)) < 0.05
    # That point is 2 km north along each column's true azimuth (the geodesic, not grid north).
    lon0, lat0 = TO_LONLAT.transform(*CENTRE)
    lon, lat = TO_LONLAT.transform(table["x"], table["y"])
    forward, _, geodesic = GEOD.inv(np.full(lon.shape, lon0), np.full(lon.shape, lat0), lon, lat)
    assert np.allclose(geodesic, table["distance_m"], rtol=1e-5)
    assert np.allclose((forward - table["azimuth_deg"] + 180) % 360 - 180, 0.0, atol=1e-6)
    assert np.allclose(table["z"], 340.0, atol=1e-3)
    assert np.all(table["foreground_m"] < 30.0)  # the plane is seen from the bottom row up
    assert np.all(table["truncated"] == 0)  # the wall's top is the skyline, 3 km short of the reach
    # Short of the wall, the plane's tangent -1.5 / d - (1 - k) d / 2R still rises at 1500 m (its
    # highest is 4.7 km off): every column's skyline is the terrain at the reach, and says so.
    short = pr.render(wall, CENTRE, azimuth=0.0, observer_height=1.5, image_width=240, refraction=k,
                      outputs=("horizon",), max_distance=1500.0).horizon
    assert np.all(short["truncated"] == 1) and np.allclose(short["distance_m"], 1500.0)


def view_map_radius(latitude):
    ellipsoid = pyproj.CRS.from_epsg(UTM).ellipsoid
    a, b = ellipsoid.semi_major_metre, ellipsoid.semi_minor_metre
    e2 = 1 - b * b / (a * a)
    w2 = 1 - e2 * math.sin(math.radians(latitude)) ** 2
    return a * math.sqrt(1 - e2) / w2


def test_cone_footprint_hides_the_cells_behind_its_silhouette(cone):
    # From 1.5 m above the plane south of the cone, the cone's back (north of its apex) is hidden,
    # its front face (south of the apex) is seen, and so is the plane in front.
    result = pr.render(cone, CENTRE, azimuth=0.0, observer_height=1.5, image_width=600,
                       outputs=("footprint",), max_distance=8000.0)
    fp = result.footprint
    gt = result.footprint_geotransform
    assert fp.shape == (result.window.ysize, result.window.xsize)

    def value_at(i, j):
        i, j = i - result.window.yoff, j - result.window.xoff
        inside = 0 <= i < fp.shape[0] and 0 <= j < fp.shape[1]
        return fp[i, j] if inside else view_map.FOOTPRINT_NODATA

    assert 1 <= value_at(360, 500) <= 16          # front face, 200 m south of the apex: seen
    assert 1 <= value_at(420, 500) <= 16          # the cone's foot, in front: seen
    assert value_at(345, 500) == 0                # 100 m past the apex: hidden
    assert value_at(320, 500) == 0                # the far face
    assert value_at(290, 500) == 0                # the plane right behind the cone (1.2 km past the apex)
    assert value_at(500, 100) == view_map.FOOTPRINT_NODATA  # due west: outside the field of view
    assert value_at(600, 500) == view_map.FOOTPRINT_NODATA  # behind the camera
    # The cells the plane hides behind the cone form the cone's shadow: at 7 km (row 150) the
    # plane is hidden across the cone's angular width and seen beyond it.
    half_width = math.degrees(math.asin(1000.0 / 3000.0))
    for j, hidden in [(500, True), (500 + 60, True), (500 + 250, False)]:
        x, y = node_xy(150, j)
        angle = math.degrees(math.atan2(x - CENTRE[0], y - CENTRE[1]))
        assert (abs(angle) < half_width - 1.0) == hidden
        assert (value_at(150, j) == 0) == hidden, (j, value_at(150, j))
    assert gt[1] == CELL and gt[5] == -CELL


def trough(path, curvature):
    """A valley rising north at 5 %, its sides climbing as `curvature` x^2 (x metres east of the
    centre): z = 300 + 0.05 y + curvature x^2. Along any line of sight from 1.5 m above the centre,
    tan(e) = 0.05 cos(a) + curvature d sin(a)^2 - 1.5 / d grows with the distance d (a the azimuth),
    so every cell of it is seen."""
    rows, cols = np.mgrid[0:1001, 0:1001]
    x, y = (cols - 500.0) * CELL, (500.0 - rows) * CELL
    heights = (300.0 + 0.05 * y + curvature * x * x).astype(np.float32)
    return str(write_geotiff(path, heights, grid_geotransform(), UTM))


def hidden_in_trough(dem, width):
    result = pr.render(dem, CENTRE, azimuth=0.0, image_width=width, curvature=False, max_distance=8000.0,
                       outputs=("footprint",))
    inside = result.footprint != view_map.FOOTPRINT_NODATA
    assert inside.sum() > 70000
    return int((result.footprint[inside] == view_map.FOOTPRINT_UNSEEN).sum())


def test_footprint_sees_every_cell_of_a_valley_rising_away(tmp_path):
    # On ground rising toward a cell, the terrain just in front of its centre reaches the centre's
    # own tangent in the limit; the cell's own ground does not count (footprint.hpp), so the
    # valley's cells, seen by a margin of 1.5 h / d (h the cell's depth, 10 to 14 m), are all seen.
    # Counting the cell's own ground, 3204 of its 77 838 cells came out hidden at 1200 px.
    assert hidden_in_trough(trough(tmp_path / "trough.tif", 2e-5), 1200) == 0
    # Sides five times steeper (900 m up at 3 km) curve the highest terrain across the columns more
    # than that margin near the valley floor, and the bound interpolated between two columns errs by
    # up to their spacing squared times that curvature: the cells called hidden (all seen, by a
    # brute-force line of sight) fall with the width, 2376, 1081 and 157 of 77 838 at 600, 1200 and
    # 2400 px (8638, 5785 and 3600 counting the cells' own ground). Asserted: 8 times fewer for 4
    # times the width.
    steep = trough(tmp_path / "steep.tif", 1e-4)
    coarse, fine = hidden_in_trough(steep, 600), hidden_in_trough(steep, 2400)
    assert fine <= coarse / 8, (coarse, fine)


def test_cylindrical_panorama_columns_are_true_azimuths(cone):
    # A 360-degree panorama: the cone's apex, 3 km north (true azimuth of the apex from the
    # observer, by the geodesic), shows in the column whose azimuth that is, within a column.
    result = pr.render(cone, CENTRE, azimuth=180.0, observer_height=1.5, image_width=1440,
                       projection="cylindrical", horizontal_fov=360.0, outputs=("distance", "horizon"),
                       max_distance=8000.0)
    camera = result.camera
    assert camera.horizontal_fov == pytest.approx(360.0)
    assert camera.image_height == round(1440 * 24.0 / (34.0 * 2 * math.pi))
    lon0, lat0 = TO_LONLAT.transform(*CENTRE)
    apex = TO_LONLAT.transform(*node_xy(350, 500))
    apex_azimuth, _, _ = GEOD.inv(lon0, lat0, *apex)
    top = int(np.nanargmax(result.horizon["elevation_deg"]))
    assert abs(((result.horizon["azimuth_deg"][top] - apex_azimuth + 180) % 360) - 180) <= 0.25 + 1e-9
    assert result.metadata["PROJECTION"] == "cylindrical"


def test_cylindrical_skyline_matches_the_planar_one_in_angle(cone):
    # Over the columns a planar 34 mm frame shares with the panorama, the skyline's elevation angle
    # agrees within 0.1 px of the planar image (the row scale f / (p cos theta) turns px into angle).
    planar = pr.render(cone, CENTRE, azimuth=10.0, observer_height=1.5, image_width=1200,
                       outputs=("distance", "horizon"), max_distance=8000.0)
    panorama = pr.render(cone, CENTRE, azimuth=10.0, observer_height=1.5, image_width=4800,
                         projection="cylindrical", horizontal_fov=120.0, outputs=("distance", "horizon"),
                         max_distance=8000.0)
    p_az = planar.horizon["azimuth_deg"]
    c_az = panorama.horizon["azimuth_deg"]
    c_tan = np.tan(np.radians(panorama.horizon["elevation_deg"]))
    p_tan = np.tan(np.radians(planar.horizon["elevation_deg"]))
    # Interpolate the panorama's skyline (in azimuth, 4x finer) to the planar columns.
    unwrap = lambda a: (a - 10.0 + 180.0) % 360.0 - 180.0  # noqa: E731
    order = np.argsort(unwrap(c_az))
    shared = np.isfinite(p_tan)
    at = np.interp(unwrap(p_az[shared]), unwrap(c_az)[order], c_tan[order])
    theta = planar.camera.column_angles()[shared]
    rows_apart = np.abs(at - p_tan[shared]) * planar.camera.row_scales(theta)
    on_cone = np.abs(unwrap(p_az[shared])) < 15.0  # away from the cone's flanks, where the skyline is steep
    assert np.nanmax(rows_apart[on_cone]) < 0.1


def test_bad_projection_inputs_name_the_parameter(cone):
    with pytest.raises(pr.ParameterError, match="HORIZONTAL_FOV"):
        pr.render(cone, CENTRE, azimuth=0.0, projection="cylindrical", horizontal_fov=361.0)
    with pytest.raises(pr.ParameterError, match="HORIZONTAL_FOV"):
        pr.render(cone, CENTRE, azimuth=0.0, horizontal_fov=90.0)
    with pytest.raises(pr.ParameterError, match="PROJECTION"):
        pr.render(cone, CENTRE, azimuth=0.0, projection="fisheye")


LEFKA = "crete_lefka_ori_srtm1/lefka_ori_srtm1_35.15-35.50N_23.75-24.30E.tif"


def _bilinear(dem_path, x, y):
    """The DEM's bilinear height at map points, from a plain GDAL read (nodes at cell centres)."""
    dataset = gdal.Open(dem_path)
    g = dataset.GetGeoTransform()
    values = dataset.GetRasterBand(1).ReadAsArray().astype(float)
    col = (x - g[0]) / g[1] - 0.5
    row = (y - g[3]) / g[5] - 0.5
    j = np.floor(col).astype(int)
    i = np.floor(row).astype(int)
    a, b = col - j, row - i
    return ((1 - a) * (1 - b) * values[i, j] + a * (1 - b) * values[i, j + 1]
            + (1 - a) * b * values[i + 1, j] + a * b * values[i + 1, j + 1])


@pytest.mark.parametrize("crs", ["geographic", "projected"])
def test_real_dem_ground_is_on_the_dem_at_the_rendered_distance(shared_dem_dir, tmp_path, crs):
    dem = str(shared_dem_dir / LEFKA)
    if crs == "projected":
        projected = str(tmp_path / "lefka_utm34.tif")
        gdal.Warp(projected, dem, dstSRS="EPSG:32634", xRes=30, yRes=30, resampleAlg="bilinear")
        dem = projected
    result = pr.render(dem, (23.90, 35.33), observer_crs="EPSG:4326", target=(24.08, 35.29),
                       target_crs="EPSG:4326", image_width=600, outputs=("distance", "ground"))
    x, y, z = result.ground
    seen = np.isfinite(result.distance)
    assert seen.mean() > 0.3
    assert np.array_equal(np.isfinite(z), seen)
    xs, ys, zs = x[seen], y[seen], z[seen]
    # Z is the DEM's bilinear height at (X, Y), within 0.01 m (a nearest-cell read errs by metres).
    assert np.max(np.abs(zs - _bilinear(dem, xs, ys))) < 0.01
    # The geodesic distance from the observer to (X, Y) is the rendered distance, within 0.1 %.
    to_lonlat = pyproj.Transformer.from_crs(pyproj.CRS.from_wkt(gdal.Open(dem).GetProjection()), 4326,
                                            always_xy=True)
    lon, lat = to_lonlat.transform(xs, ys)
    _, _, geodesic = GEOD.inv(np.full(lon.shape, 23.90), np.full(lon.shape, 35.33), lon, lat)
    assert np.max(np.abs(geodesic / result.distance[seen] - 1.0)) < 1e-3


@pytest.mark.skipif(shutil.which("gdal_viewshed") is None, reason="gdal_viewshed is not installed")
def test_footprint_agrees_with_gdal_viewshed(shared_dem_dir, tmp_path):
    # Lefka Ori in UTM 34N at 30 m, from the Omalos plateau over 6 km, with gdal_viewshed's
    # refraction k = 1/7 (its -cc 0.85714). Inside our field of view the visible sets' Jaccard
    # index must reach 0.93 (0.95 to 0.96 at 15 km in `make bench`), and 99.5 % of cells agree.
    dem = str(tmp_path / "lefka_utm34.tif")
    gdal.Warp(dem, str(shared_dem_dir / LEFKA), dstSRS="EPSG:32634", xRes=30, yRes=30, resampleAlg="bilinear")
    to_utm = pyproj.Transformer.from_crs(4326, 32634, always_xy=True)
    observer = to_utm.transform(23.90, 35.33)
    target = to_utm.transform(24.08, 35.29)
    k = 1.0 / 7.0
    result = pr.render(dem, observer, target=target, image_width=1200, refraction=k, max_distance=6000.0,
                       outputs=("footprint",))
    out = str(tmp_path / "viewshed.tif")
    subprocess.run(["gdal_viewshed", "-q", "-ox", str(observer[0]), "-oy", str(observer[1]), "-oz", "1.5",
                    "-tz", "0", "-md", "6000", "-cc", str(1 - k), dem, out], check=True)
    ours, theirs = result.footprint, visible_on_window(dem, out, result.window)
    inside = result.footprint != view_map.FOOTPRINT_NODATA
    seen = (result.footprint >= 1) & inside
    visible = theirs & inside
    jaccard = (seen & visible).sum() / (seen | visible).sum()
    assert visible.sum() > 200
    assert jaccard >= 0.93, jaccard
    agreement = np.mean(seen[inside] == visible[inside])
    print(f"cells {inside.sum()}, ours {seen.sum()}, gdal_viewshed {visible.sum()}, agreement {agreement:.4f}, "
          f"jaccard {jaccard:.4f}")
    assert agreement >= 0.99


def test_horizon_csv_and_ground_files(cone, tmp_path):
    result = pr.render(cone, CENTRE, azimuth=0.0, image_width=120, outputs=("view", "ground", "horizon",
                                                                            "footprint"))
    written = pr.save(result, ground=str(tmp_path / "ground.tif"), horizon_csv=str(tmp_path / "horizon.csv"),
                      footprint=str(tmp_path / "footprint.tif"))
    dataset = gdal.Open(written["ground"])
    assert dataset.RasterCount == 3
    assert gdal.GetDataTypeName(dataset.GetRasterBand(1).DataType) == "Float64"
    assert np.allclose(dataset.ReadAsArray(), result.ground, equal_nan=True)
    lines = open(written["horizon"]).read().splitlines()
    assert lines[0] == ",".join(view_map.HORIZON_FIELDS)
    assert len(lines) == 121
    footprint = gdal.Open(written["footprint"])
    assert footprint.GetRasterBand(1).GetNoDataValue() == 255
    # The view's value layout is the view's alone, and the footprint, on the DEM's grid, has no film
    # coordinates; both keep the camera.
    assert "VALUE_LAYOUT" not in footprint.GetMetadata() and "IMAGE_COORDINATES" not in footprint.GetMetadata()
    assert "VALUE_LAYOUT" not in dataset.GetMetadata() and "IMAGE_COORDINATES" in dataset.GetMetadata()
    assert footprint.GetMetadata()["FOCAL_LENGTH_MM"] == dataset.GetMetadata()["FOCAL_LENGTH_MM"] == "34"
    assert pyproj.CRS.from_wkt(footprint.GetProjection()).to_epsg() == UTM
    assert footprint.GetGeoTransform() == pytest.approx(result.footprint_geotransform)


# ---------------------------------------------------------------- map outputs from levels read apart


@pytest.fixture(scope="module")
def tilted(tmp_path_factory):
    """A plane rising 2 % east and 1 % north over 3072 x 3072 cells of 5 m, large enough to be read by
    levels: every level's mean of a plane is the plane at the block's centre, so its bilinear surface is
    the plane, exactly as the full-resolution cells' is."""
    rows, cols = np.mgrid[0:3072, 0:3072].astype(np.float64)
    heights = (400.0 + 0.02 * (cols + 0.5) * 5.0 + 0.01 * (3072 - rows - 0.5) * 5.0).astype(np.float32)
    path = tmp_path_factory.mktemp("tilted") / "tilted.tif"
    return str(write_geotiff(path, heights, (ORIGIN[0], 5.0, 0.0, ORIGIN[1], 0.0, -5.0), UTM, options=["TILED=YES"]))


def test_the_horizon_csv_is_written_with_its_column_types(cone, tmp_path):
    """pr.save's horizon CSV gets horizon.csvt, one quoted type a column (GDAL's convention), which GDAL
    reads with it: column and truncated as integers, the rest as reals (the values as the CSV holds them,
    NaN as empty); a stale .csvt is replaced, a read-only one refused before anything is written, and kept."""
    from osgeo import ogr

    result = pr.render(cone, CENTRE, azimuth=0.0, image_width=120, outputs=("view", "horizon"))
    types = tmp_path / "horizon.csvt"
    types.write_text('"Integer","String"\n')
    written = pr.save(result, horizon_csv=str(tmp_path / "horizon.csv"))["horizon"]
    assert types.read_text() == ",".join('"Integer"' if name in view_map.HORIZON_INTEGER_FIELDS else '"Real"'
                                         for name in view_map.HORIZON_FIELDS) + "\n"
    source = ogr.Open(written)
    layer = source.GetLayer(0)
    definition = layer.GetLayerDefn()
    assert [(definition.GetFieldDefn(i).GetName(), definition.GetFieldDefn(i).GetType())
            for i in range(definition.GetFieldCount())] == [
        (name, ogr.OFTInteger if name in view_map.HORIZON_INTEGER_FIELDS else ogr.OFTReal)
        for name in view_map.HORIZON_FIELDS]
    rows = {feature.GetField("column"): feature for feature in layer}
    assert len(rows) == 120
    for column in range(120):
        distance = result.horizon["distance_m"][column]
        row = rows[column]
        if np.isfinite(distance):
            assert row.GetField("distance_m") == distance  # repr: exact
        else:
            assert not row.IsFieldSet("distance_m") or row.IsFieldNull("distance_m")
    source = layer = None
    types.chmod(0o444)
    before = (tmp_path / "horizon.csv").read_bytes(), types.read_text()
    with pytest.raises(pr.ParameterError, match=r"OUTPUT_HORIZON_CSV: its column types .*horizon\.csvt is read-only"):
        pr.save(result, horizon_csv=str(tmp_path / "horizon.csv"))
    assert ((tmp_path / "horizon.csv").read_bytes(), types.read_text()) == before


def _tilted_height(x, y):
    return 400.0 + 0.02 * (x - ORIGIN[0]) + 0.01 * (y - (ORIGIN[1] - 3072 * 5.0))


def test_ground_and_horizon_are_read_from_the_levels_the_view_read(tilted):
    """The ground under each pixel and the horizon's points take their heights from the levels of detail
    the view read (no full-resolution window is read for them): on the plane, Z is the plane's height at
    X, Y within a millimetre, and X, Y are those of the same render read in one window wherever the two
    renders put a pixel at the same distance (within a micrometre)."""
    view = dict(observer=(ORIGIN[0] + 800.0, ORIGIN[1] - 15000.0), observer_height=300.0, azimuth=40.0,
                max_distance=15000.0, image_width=600, outputs=("view", "distance", "classes", "ground", "horizon"))
    apart = pr.render(tilted, **view)
    whole = pr.render(tilted, read="wedge", **view)
    assert len(apart.read_levels) >= 3 and apart.cells_read < 0.6 * whole.cells_read
    assert apart.metadata["DEM_READ"].startswith("level 0 (1 x 1 cells a node)")
    for result in (apart, whole):
        x, y, z = result.ground
        seen = np.isfinite(result.distance)
        assert seen.sum() > 50000 and np.all(np.isfinite(z[seen]))
        np.testing.assert_allclose(z[seen], _tilted_height(x[seen], y[seen]), rtol=0, atol=1e-3)
        horizon = result.horizon
        shown = np.isfinite(horizon["z"])
        assert shown.sum() > 500
        np.testing.assert_allclose(horizon["z"][shown], _tilted_height(horizon["x"][shown], horizon["y"][shown]),
                                   rtol=0, atol=1e-3)
    same = np.isfinite(apart.distance) & (apart.distance == whole.distance)
    assert same.sum() > 10000
    for plane_index in (0, 1):
        np.testing.assert_allclose(apart.ground[plane_index][same], whole.ground[plane_index][same], rtol=0, atol=1e-6)


def test_ground_of_levels_takes_each_pixel_from_the_level_its_distance_reads():
    """_core.ground over two levels: a pixel nearer than level 1's start reads level 0, one at or beyond
    it level 1, at node (col - 1/2) / 2 - origin of the level-0 node (col, row) its point maps to."""
    from perspective_relief import _core

    level0 = np.full((8, 8), 10.0, dtype=np.float32)
    level1 = np.full((4, 4), 20.0, dtype=np.float32)
    level1[1:, :] = 30.0  # rows 1 on: a point mapping to level-1 row 1.0 or more reads 30
    # The frame map: frame (x, y) in metres to level-0 node (col, row) = (x, y) / 10, over 100 m.
    ticks = np.arange(0.0, 101.0, 10.0)
    map_col = np.tile(ticks / 10.0, (len(ticks), 1))
    map_row = map_col.T.copy()
    distance = np.array([[20.0, 39.0, 40.0, 41.0]], dtype=np.float32)
    azimuths = np.full(4, 0.0)  # due north: frame point (0, d), node (0, d / 10)
    transform = (1000.0, 1.0, 0.0, 2000.0, 0.0, -1.0)
    ground = _core.ground(distance, azimuths, [level0, level1], map_col, map_row, (0.0, 0.0), 10.0, transform,
                          origins=[(0, 0), (0, 0)], level_starts=[0.0, 40.0])
    np.testing.assert_array_equal(ground[2, 0], [10.0, 10.0, 30.0, 30.0])  # level-1 rows (4 - 1/2) / 2 = 1.75 on
    np.testing.assert_allclose(ground[1, 0], 2000.0 - distance[0] / 10.0)  # Y from the level-0 node, any level
    shifted = _core.ground(distance, azimuths, [level0, level1], map_col, map_row, (0.0, 0.0), 10.0, transform,
                           origins=[(0, 0), (0, 1)], level_starts=[0.0, 40.0])
    assert shifted[2, 0, 2] == pytest.approx(20.0 + 10.0 * 0.75)  # row 0.75 of the grid: between 20 and 30
    one = _core.ground(distance, azimuths, level0, map_col, map_row, (0.0, 0.0), 10.0, transform)
    np.testing.assert_array_equal(one[2, 0], 10.0)
    # One level read apart from an origin: the origin moves its nodes as at any level.
    ramp = np.tile(np.arange(8, dtype=np.float32), (8, 1)).T.copy()  # z = row
    moved = _core.ground(distance, azimuths, [ramp], map_col, map_row, (0.0, 0.0), 10.0, transform,
                         origins=[(0, 2)], level_starts=[0.0])
    np.testing.assert_allclose(moved[2, 0], distance[0] / 10.0 - 2.0)
    # One window with level_starts: its mean levels, as the core builds them (level 1 of z = row at level-1
    # row r is the mean of rows 2r and 2r + 1, so the plane z = row again).
    built = _core.ground(distance, azimuths, ramp, map_col, map_row, (0.0, 0.0), 10.0, transform,
                         level_starts=[0.0, 40.0])
    np.testing.assert_allclose(built[2, 0], distance[0] / 10.0)
    steps = np.where(np.arange(8) % 2 == 0, 0.0, 1.0).astype(np.float32)[:, None] * np.ones((1, 8), np.float32)
    built = _core.ground(distance, azimuths, np.ascontiguousarray(steps), map_col, map_row, (0.0, 0.0), 10.0,
                         transform, level_starts=[0.0, 40.0])
    np.testing.assert_allclose(built[2, 0], [0.0, 0.1, 0.5, 0.5])  # rows 2, 3.9 of the cells; level 1's mean 0.5


@pytest.mark.parametrize("case", ["no-origins", "origins-for-one", "lengths", "decreasing", "not-from-zero",
                                  "more-levels-than-the-window-makes"])
def test_ground_of_levels_refuses_what_does_not_fit(case):
    from perspective_relief import _core

    grid = np.zeros((4, 4), dtype=np.float32)
    ticks = np.arange(0.0, 31.0, 10.0)
    map_col = np.tile(ticks / 10.0, (len(ticks), 1))
    args = (np.zeros((1, 2), dtype=np.float32), np.zeros(2), [grid, grid], map_col, map_col.T.copy(), (0.0, 0.0),
            10.0, (0.0, 1.0, 0.0, 0.0, 0.0, -1.0))
    keywords = {"no-origins": dict(),
                "origins-for-one": dict(origins=[(0, 0)]),
                "lengths": dict(origins=[(0, 0), (0, 0)], level_starts=[0.0]),
                "decreasing": dict(origins=[(0, 0), (0, 0)], level_starts=[0.0, -1.0]),
                "not-from-zero": dict(origins=[(0, 0), (0, 0)], level_starts=[5.0, 10.0]),
                "more-levels-than-the-window-makes": dict(level_starts=[0.0, 10.0, 20.0, 30.0])}[case]
    if case in ("origins-for-one", "more-levels-than-the-window-makes"):
        args = args[:2] + (grid,) + args[3:]
        keywords.setdefault("level_starts", [0.0])
    with pytest.raises(ValueError, match="origins|level_starts"):
        _core.ground(*args, **keywords)


@pytest.fixture(scope="module")
def rough(tmp_path_factory):
    """Hills with 0.3 m of noise a cell over 3072 x 3072 cells of 5 m (too little for the relief rule to
    lower lod_pixels): its levels' means differ from its cells by decimetres, so that a height taken from
    another level than the view's shows."""
    rows, cols = np.mgrid[0:3072, 0:3072].astype(np.float32)
    heights = 400.0 + 60.0 * np.sin(cols / 97.0) * np.cos(rows / 131.0) + 25.0 * np.sin((cols + 2 * rows) / 41.0)
    heights += np.random.default_rng(7).normal(0.0, 0.3, heights.shape).astype(np.float32)
    folder = tmp_path_factory.mktemp("rough")
    dem = str(write_geotiff(folder / "rough.tif", heights.astype(np.float32), (ORIGIN[0], 5.0, 0.0, ORIGIN[1], 0.0, -5.0),
                            UTM, options=["TILED=YES"]))
    from perspective_relief import api

    return dem, api.build_maxima(dem, str(folder / "rough_maxima.tif"))


@pytest.mark.parametrize("mode", ["levels", "one window", "panorama", "maxima"])
def test_the_horizons_heights_are_those_the_view_saw_its_elevation_from(rough, mode):
    """Curvature off, a horizon point at distance d and height z seen at elevation e gives z - d tan(e) = the
    eye's height, the same for every column (within 5 mm), whichever way the view read the terrain: by
    levels, in one window with the mean levels the core built (coarse levels read sooner), as a 360-degree
    panorama, and with the far terrain the maxima prove hidden left unread. A height read from another
    level than the view's misses by decimetres on this DEM."""
    dem, maxima = rough
    view = dict(observer=(ORIGIN[0] + 900.0, ORIGIN[1] - 14000.0), observer_height=40.0, azimuth=40.0,
                max_distance=15000.0, image_width=600, curvature=False, outputs=("view", "distance", "horizon"))
    extra = {"levels": dict(),
             "one window": dict(read="wedge", sampling={"lod_pixels": 3.0}),
             "panorama": dict(projection="cylindrical", horizontal_fov=360.0, image_width=1200),
             "maxima": dict(dem_maxima=maxima)}[mode]
    result = pr.render(dem, **dict(view, **extra))
    assert bool(result.read_levels) == (mode != "one window")
    if mode == "one window":
        assert result.levels >= 3  # the core's own mean levels
    if mode == "maxima":
        assert "proved hidden" in result.metadata["DEM_READ"]
    horizon = result.horizon
    shown = np.isfinite(horizon["z"])
    assert shown.sum() > 0.5 * len(shown)
    eye = horizon["z"][shown] - horizon["distance_m"][shown] * np.tan(np.radians(horizon["elevation_deg"][shown]))
    assert np.ptp(eye) < 5e-3, (mode, float(np.ptp(eye)))
