"""The map outputs of ``perspective:render`` through ``processing.run`` and ``qgis_process``:
OUTPUT_GROUND, OUTPUT_FOOTPRINT, OUTPUT_HORIZON, OUTPUT_HORIZON_CSV, and a cylindrical
panorama, on a projected DEM (UTM 35N) and on a geographic one (the SRTM3 sample)."""
import csv
import json
import re
from xml.etree import ElementTree

import numpy as np
import pytest
from osgeo import gdal

from perspective_relief import view_map
from perspective_relief.sample_data import OBSERVER_LONLAT, TARGET_LONLAT
from tests.qgis import terrain
from tests.qgis_env import run_qgis_process
from tests.rasters import read_only_csv_types


def run(parameters):
    import processing

    return processing.run("perspective:render", parameters)


@pytest.mark.parametrize("dem_kind", ["projected", "geographic"])
def test_map_outputs_through_processing_run(qgis_app, jacksboro_tif, tmp_path, dem_kind):
    from qgis.core import QgsVectorLayer

    if dem_kind == "projected":
        dem = terrain.ridge_dem(tmp_path / "ridge.tif")
        observer, target = terrain.lonlat_arg(terrain.OBSERVER), terrain.lonlat_arg(terrain.TARGET)
        epsg = terrain.EPSG
    else:
        dem = jacksboro_tif
        observer, target = terrain.point_arg(*OBSERVER_LONLAT, 4326), terrain.point_arg(*TARGET_LONLAT, 4326)
        epsg = 4326
    out = {key: str(tmp_path / name) for key, name in [
        ("OUTPUT_DISTANCE", "distance.tif"), ("OUTPUT_GROUND", "ground.tif"), ("OUTPUT_FOOTPRINT", "footprint.tif"),
        ("OUTPUT_HORIZON", "horizon.gpkg"), ("OUTPUT_HORIZON_CSV", "horizon.csv")]}
    results = run({"DEM": str(dem), "OBSERVER": observer, "TARGET": target, "IMAGE_WIDTH": 300,
                   "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None, **out})
    distance = gdal.Open(results["OUTPUT_DISTANCE"]).ReadAsArray()
    ground_ds = gdal.Open(results["OUTPUT_GROUND"])
    ground = ground_ds.ReadAsArray()
    assert ground.shape == (3,) + distance.shape
    assert np.array_equal(np.isfinite(ground[2]), np.isfinite(distance))
    from pyproj import CRS
    footprint_ds = gdal.Open(results["OUTPUT_FOOTPRINT"])
    assert CRS.from_wkt(footprint_ds.GetProjection()).to_epsg() == epsg
    footprint = footprint_ds.ReadAsArray()
    assert ((footprint >= 1) & (footprint <= 16)).any() and (footprint == 0).any() and (footprint == 255).any()
    entries = {entry.get("value"): entry.attrib
               for entry in ElementTree.parse(tmp_path / "footprint.qml").iter("paletteEntry")}
    # Hidden cells in a partly clear neutral grey, so the map below shows and no class is taken for them.
    assert entries["0"] == {"value": "0", "color": "#606060", "alpha": "150", "label": "not seen"}
    assert entries["1"]["label"] == "0 – 100 m" and entries["1"]["alpha"] == "255"
    layer = QgsVectorLayer(results["OUTPUT_HORIZON"], "horizon", "ogr")
    assert layer.isValid()
    assert [f.name() for f in layer.fields() if f.name() != "fid"] == list(view_map.HORIZON_FIELDS)
    assert layer.crs().postgisSrid() == epsg
    features = list(layer.getFeatures())
    assert 0 < len(features) <= 300
    with open(results["OUTPUT_HORIZON_CSV"]) as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 300
    first = features[0]
    row = rows[int(first["column"])]
    assert float(row["distance_m"]) == pytest.approx(first["distance_m"], rel=1e-9)
    assert first.geometry().constGet().x() == pytest.approx(float(row["x"]), rel=1e-12)
    # The skyline's ground point is the topmost ground pixel's: its distance is within the
    # depth of a pixel of that pixel's distance.
    column = int(first["column"])
    top = int(np.argmax(np.isfinite(distance[:, column])))
    assert first["distance_m"] == pytest.approx(float(distance[top, column]), rel=0.05)


def test_cylindrical_panorama_through_qgis_process(jacksboro_tif, tmp_path):
    wanted = {"OUTPUT_DISTANCE": str(tmp_path / "pano_distance.tif"),
              "OUTPUT_HORIZON_CSV": str(tmp_path / "pano_horizon.csv")}
    result = run_qgis_process(["--json", "run", "perspective:render", "--",
                               f"DEM={jacksboro_tif}", f"OBSERVER={terrain.point_arg(*OBSERVER_LONLAT, 4326)}",
                               "AZIMUTH=240", "PROJECTION=1", "HORIZONTAL_FOV=360", "IMAGE_WIDTH=720",
                               *(f"{k}={v}" for k, v in wanted.items())], timeout=180)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    assert report["results"]["OUTPUT_HORIZON_CSV"] == wanted["OUTPUT_HORIZON_CSV"]
    dataset = gdal.Open(wanted["OUTPUT_DISTANCE"])
    metadata = dataset.GetMetadata()
    assert metadata["PROJECTION"] == "cylindrical"
    assert float(metadata["HORIZONTAL_FOV_DEG"]) == pytest.approx(360.0)
    assert dataset.RasterXSize == 720
    with open(wanted["OUTPUT_HORIZON_CSV"]) as stream:
        azimuths = [float(r["azimuth_deg"]) for r in csv.DictReader(stream)]
    steps = np.diff(np.unwrap(np.radians(azimuths)))
    assert np.allclose(np.degrees(steps), 0.5, atol=1e-9)  # equal steps of azimuth
    # The axis is the image's centre: column 0's centre lies half a turn less a half step to its left.
    assert (azimuths[0] - (240.0 - 180.0 + 0.25) + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-9)


def test_bad_fov_fails_naming_horizontal_fov(qgis_app, jacksboro_tif, tmp_path):
    from qgis.core import QgsProcessingException

    with pytest.raises(QgsProcessingException) as caught:
        run({"DEM": str(jacksboro_tif), "OBSERVER": terrain.point_arg(*OBSERVER_LONLAT, 4326), "AZIMUTH": 10,
             "PROJECTION": 1, "HORIZONTAL_FOV": 400, "OUTPUT_DISTANCE": str(tmp_path / "d.tif"),
             "OUTPUT_VIEW": None, "OUTPUT_CLASSES": None})
    assert "HORIZONTAL_FOV" in str(caught.value)


def _uint16_drape(path, scale):
    """An RGB drape over the ridge DEM in UInt16: a west half and an east half, 100 and 200 times `scale`."""
    from tests.rasters import write_geotiff

    half = np.zeros((terrain.SIZE, terrain.SIZE), dtype=float)
    half[:, terrain.SIZE // 2:] = 1.0
    rgb = np.stack([100 + 100 * half, 200 - 100 * half, 150 + 0 * half]) * scale
    return str(write_geotiff(path, rgb.astype(np.uint16), terrain.GEOTRANSFORM, terrain.EPSG))


def test_drape_warnings_reach_the_processing_log(qgis_app, tmp_path):
    # A UInt16 drape of 12-bit values that does not declare NBITS is stretched over its own values,
    # and a drape given without OUTPUT_DRAPED drapes nothing: each is said in the log, by key.
    import processing

    from tests.qgis.feedback import recording_feedback

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    drape = _uint16_drape(tmp_path / "drape16.tif", 16)
    base = {"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
            "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 200, "DRAPE": drape,
            "OUTPUT_VIEW": str(tmp_path / "view.tif"), "OUTPUT_DISTANCE": None, "OUTPUT_CLASSES": None}
    feedback = recording_feedback()
    results = processing.run("perspective:render", {**base, "OUTPUT_DRAPED": str(tmp_path / "draped.tif")},
                             feedback=feedback)
    stretched = [w for w in feedback.warnings if w.startswith("DRAPE: its UInt16 colours")]
    assert len(stretched) == 1 and "2 to 98 % of the file's values" in stretched[0], feedback.warnings
    metadata = gdal.Open(results["OUTPUT_DRAPED"]).GetMetadata()
    assert metadata["DRAPE_COLOURS"].startswith("UInt16 colours 1600 to 3200 taken to 0 to 255")
    feedback = recording_feedback()
    processing.run("perspective:render", base, feedback=feedback)
    assert any(w.startswith("DRAPE: a drape is given but the draped view is not asked for") for w in
               feedback.warnings), feedback.warnings


def test_an_unstyled_output_shown_in_a_styled_ones_qml_is_refused_by_processing_and_qgis_process(qgis_app, tmp_path):
    """OUTPUT_DRAPED at v.tiff takes no style, but QGIS would show it in v.qml, the style OUTPUT_VIEW at
    v.tif takes: refused by key before anything is written, through processing.run and qgis_process."""
    import processing
    from qgis.core import QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    drape = _uint16_drape(tmp_path / "drape16.tif", 1)
    out = tmp_path / "out"
    parameters = {"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
                  "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 200, "DRAPE": drape,
                  "OUTPUT_VIEW": str(out / "v.tif"), "OUTPUT_DRAPED": str(out / "v.tiff"), "OUTPUT_DISTANCE": None,
                  "OUTPUT_CLASSES": None}
    expected = (f"OUTPUT_DRAPED: {out / 'v.tiff'} would be shown in {out / 'v.qml'}, the style of OUTPUT_VIEW's file; "
                "give each output a name of its own")
    with pytest.raises(QgsProcessingException) as caught:
        processing.run("perspective:render", parameters)
    assert expected in str(caught.value), str(caught.value)
    result = run_qgis_process(["run", "perspective:render", "--"] +
                              [f"{key}={value}" for key, value in parameters.items() if value is not None])
    assert result.returncode != 0 and expected in result.stderr + result.stdout, result.stderr[-2000:]
    assert not out.exists() or not any(out.iterdir())


def test_the_horizon_and_ground_of_a_fine_dem_are_read_by_levels_through_processing(qgis_app, tmp_path):
    """On a DEM finer than the pixels, OUTPUT_HORIZON and OUTPUT_GROUND take the levels of detail the view
    reads: the log's DEM read lists the levels, and the horizon's heights lie on the DEM's plane."""
    import processing
    from qgis.core import QgsVectorLayer

    from tests.qgis.feedback import recording_feedback
    from tests.rasters import write_geotiff

    origin = (500000.0, 3960000.0)
    rows, cols = np.mgrid[0:3072, 0:3072].astype(np.float64)
    heights = (400.0 + 0.02 * (cols + 0.5) * 5.0 - 0.01 * (rows + 0.5) * 5.0).astype(np.float32)
    dem = write_geotiff(tmp_path / "fine.tif", heights, (origin[0], 5.0, 0.0, origin[1], 0.0, -5.0), terrain.EPSG,
                        options=["TILED=YES"])
    del rows, cols, heights
    feedback = recording_feedback()
    results = processing.run("perspective:render", {
        "DEM": str(dem), "OBSERVER": f"{origin[0] + 800.0},{origin[1] - 15000.0} [EPSG:{terrain.EPSG}]",
        "AZIMUTH": 40.0, "OBSERVER_HEIGHT": 300.0, "MAX_DISTANCE": 15000.0, "IMAGE_WIDTH": 600,
        "OUTPUT_HORIZON": str(tmp_path / "horizon.gpkg"), "OUTPUT_GROUND": str(tmp_path / "ground.tif"),
        "OUTPUT_VIEW": str(tmp_path / "view.tif")}, feedback=feedback)
    read = [line for line in feedback.infos if line.startswith("DEM read:")]
    assert read and "level 0 (1 x 1 cells a node)" in read[0] and "level 2" in read[0], read
    layer = QgsVectorLayer(results["OUTPUT_HORIZON"], "horizon", "ogr")
    points = [(f["x"], f["y"], f["z"]) for f in layer.getFeatures()]
    assert len(points) > 500
    for x, y, z in points:
        assert z == pytest.approx(400.0 + 0.02 * (x - origin[0]) + 0.01 * (y - origin[1]), abs=1e-3)
    ground = gdal.Open(results["OUTPUT_GROUND"]).ReadAsArray()
    seen = np.isfinite(ground[2])
    np.testing.assert_allclose(ground[2][seen], 400.0 + 0.02 * (ground[0][seen] - origin[0])
                               + 0.01 * (ground[1][seen] - origin[1]), rtol=0, atol=1e-3)


def test_the_horizon_layer_as_a_csv_table_is_written_unstyled(qgis_app, tmp_path):
    """OUTPUT_HORIZON at a .csv (a table without geometry, which takes no style) is written, its rows the
    horizon's points; it failed with a traceback styling a layer that has no renderer."""
    import csv

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    results = run({"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
                   "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 120, "OUTPUT_VIEW": None,
                   "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": None, "OUTPUT_HORIZON": str(tmp_path / "horizon.csv")})
    with open(results["OUTPUT_HORIZON"]) as stream:
        rows = list(csv.DictReader(stream))
    assert rows and set(view_map.HORIZON_FIELDS) <= set(rows[0]), rows[:1]
    assert not (tmp_path / "horizon.qml").exists()


@pytest.mark.parametrize("provider", ["ogr", "delimitedtext"])
def test_the_horizon_as_csv_loads_in_qgis_with_its_types(qgis_app, tmp_path, provider):
    """OUTPUT_HORIZON_CSV (written by the plugin) and OUTPUT_HORIZON at a .csv (written by QGIS) each get
    the .csvt of their columns' types, which QGIS reads with them (by OGR, and by the Delimited Text
    provider): column and truncated load as integers, the rest as reals, equal to the horizon's GeoPackage
    layer's; without it every column loaded as text."""
    from qgis.core import QgsVectorLayer
    from qgis.PyQt.QtCore import QVariant

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    results = run({"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
                   "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 120, "OUTPUT_VIEW": None,
                   "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": None, "OUTPUT_HORIZON_CSV": str(tmp_path / "plugin.csv")})
    layers = run({"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
                  "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 120, "OUTPUT_VIEW": None,
                  "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": None, "OUTPUT_HORIZON": str(tmp_path / "layer.csv")})
    gpkg = run({"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
                "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 120, "OUTPUT_VIEW": None,
                "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": None, "OUTPUT_HORIZON": str(tmp_path / "layer.gpkg")})
    expected = {int(f["column"]): f for f in QgsVectorLayer(gpkg["OUTPUT_HORIZON"], "gpkg", "ogr").getFeatures()}
    types = ['"Integer"' if name in view_map.HORIZON_INTEGER_FIELDS else '"Real"' for name in view_map.HORIZON_FIELDS]
    for path in (results["OUTPUT_HORIZON_CSV"], layers["OUTPUT_HORIZON"]):
        assert open(path[:-4] + ".csvt").read() == ",".join(types) + "\n", path
        uri = path if provider == "ogr" else f"file://{path}?type=csv&geomType=none"
        table = QgsVectorLayer(uri, "horizon", provider)
        assert table.isValid(), path
        assert [(f.name(), f.type() in (QVariant.Int, QVariant.LongLong) if f.name() in view_map.HORIZON_INTEGER_FIELDS
                 else f.type() == QVariant.Double) for f in table.fields()] == \
            [(name, True) for name in view_map.HORIZON_FIELDS], path
        rows = {row["column"]: row for row in table.getFeatures()}
        assert len(expected) > 0 and set(expected) <= set(rows), path
        for column, feature in expected.items():
            for name in view_map.HORIZON_FIELDS:
                assert rows[column][name] == pytest.approx(feature[name], rel=1e-12), (path, name)


def test_a_read_only_csvt_beside_the_horizon_csv_is_refused_and_kept(qgis_app, tmp_path):
    """The .csvt is written with the horizon's CSV: a read-only one is refused before the render, naming
    OUTPUT_HORIZON_CSV, and kept, where the new CSV would have been read with its old types."""
    from qgis.core import QgsProcessingException

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    types, expected = read_only_csv_types(tmp_path, "horizon", "OUTPUT_HORIZON_CSV")
    # matched, not kept (as caught): its traceback would hold the run's layers past QGIS's exit
    with pytest.raises(QgsProcessingException, match=re.escape(expected)):
        run({"DEM": str(dem), "OBSERVER": terrain.lonlat_arg(terrain.OBSERVER),
             "TARGET": terrain.lonlat_arg(terrain.TARGET), "IMAGE_WIDTH": 120, "OUTPUT_VIEW": None,
             "OUTPUT_CLASSES": None, "OUTPUT_DISTANCE": None,
             "OUTPUT_HORIZON_CSV": str(tmp_path / "horizon.csv")})
    assert types.read_text() == '"String"\n' and (types.stat().st_mode & 0o777) == 0o444
    assert sorted(p.name for p in tmp_path.iterdir()) == ["horizon.csvt", "ridge.tif"]
