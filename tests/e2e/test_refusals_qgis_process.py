"""Refusals as a ``qgis_process`` user meets them: a DEM window too large for the memory there is
(under ``ulimit -v``), a read-only output, a folder that cannot be created and a target in degrees
given without its CRS. Each prints the
message with the parameter key and the fix, and no Python traceback."""
import resource
import subprocess

from osgeo import gdal, osr

from tests.qgis import terrain
from tests.qgis_env import QGIS_PROCESS

TIMEOUT = 180


def run(arguments, address_space=None):
    def limit():
        if address_space:
            resource.setrlimit(resource.RLIMIT_AS, (address_space, resource.RLIM_INFINITY))

    return subprocess.run([str(QGIS_PROCESS), "run", "perspective:render", "--", *arguments],
                          stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=TIMEOUT,
                          preexec_fn=limit, check=False)


def sparse_dem(path, n):
    dataset = gdal.GetDriverByName("GTiff").Create(str(path), n, n, 1, gdal.GDT_Float32,
                                                   ["SPARSE_OK=TRUE", "TILED=YES"])
    dataset.SetGeoTransform((500000.0, 1.0, 0.0, 4400000.0 + n, 0.0, -1.0))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(terrain.EPSG)
    dataset.SetProjection(srs.ExportToWkt())
    dataset = None
    return str(path)


def test_a_dem_window_too_large_for_memory_is_refused_without_a_traceback(tmp_path):
    # A 1 m DEM; 40 km of reach reads an 80000 x 40000 window. The view alone would be read by levels of
    # detail (a few million cells), but the footprint maps every cell of the full-resolution window.
    n = 80000
    dem = sparse_dem(tmp_path / "huge.tif", n)
    result = run([f"DEM={dem}", f"OBSERVER={500000 + n / 2},{4400000 + n / 2} [EPSG:{terrain.EPSG}]", "AZIMUTH=0",
                  "MAX_DISTANCE=40000", "IMAGE_WIDTH=400", f"OUTPUT_VIEW={tmp_path / 'view.tif'}",
                  f"OUTPUT_DISTANCE={tmp_path / 'distance.tif'}", f"OUTPUT_CLASSES={tmp_path / 'classes.tif'}",
                  f"OUTPUT_FOOTPRINT={tmp_path / 'footprint.tif'}"],
                 address_space=8_000_000 * 1024)
    text = result.stdout + result.stderr
    assert result.returncode != 0, text[-3000:]
    assert "MAX_DISTANCE: the DEM window this view reads" in text, text[-3000:]
    assert "shorten MAX_DISTANCE, use a coarser DEM" in text, text[-3000:]
    assert "Traceback" not in text and "MemoryError" not in text, text[-3000:]
    assert not any(p.name.endswith(("view.tif", "distance.tif", "classes.tif", "footprint.tif"))
                   for p in tmp_path.iterdir())


def test_a_read_only_output_is_refused_without_a_traceback(tmp_path):
    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    view = tmp_path / "view.tif"
    view.write_bytes(b"the user's own")
    view.chmod(0o444)
    result = run([f"DEM={dem}", f"OBSERVER={terrain.point_arg(*terrain.OBSERVER, terrain.EPSG)}", "AZIMUTH=0",
                  "IMAGE_WIDTH=120", f"OUTPUT_VIEW={view}"])
    text = result.stdout + result.stderr
    assert result.returncode != 0
    assert "OUTPUT_VIEW:" in text and "is read-only; make it writable (chmod u+w)" in text, text[-3000:]
    assert "Traceback" not in text
    assert view.read_bytes() == b"the user's own"


def test_a_read_only_file_where_qgis_writes_the_horizon_layer_is_refused_and_kept(tmp_path):
    """OUTPUT_HORIZON=z.json, which QGIS writes at z.json.geojson: a read-only z.json.geojson is refused,
    naming the parameter and both names, and kept (it was replaced, its mode 444 to 644)."""
    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    written = tmp_path / "z.json.geojson"
    written.write_bytes(b"the user's own")
    written.chmod(0o444)
    result = run([f"DEM={dem}", f"OBSERVER={terrain.point_arg(*terrain.OBSERVER, terrain.EPSG)}", "AZIMUTH=0",
                  "IMAGE_WIDTH=120", f"OUTPUT_VIEW={tmp_path / 'view.tif'}", f"OUTPUT_HORIZON={tmp_path / 'z.json'}"])
    text = result.stdout + result.stderr
    assert result.returncode != 0, text[-3000:]
    assert (f"OUTPUT_HORIZON: {written} (the file QGIS writes for {tmp_path / 'z.json'}) is read-only; make it "
            "writable (chmod u+w) or choose another file") in text, text[-3000:]
    assert "Traceback" not in text
    assert written.read_bytes() == b"the user's own" and (written.stat().st_mode & 0o777) == 0o444
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ridge.tif", "z.json.geojson"]

def test_a_read_only_dbf_beside_the_horizon_shapefile_is_refused_and_kept(tmp_path):
    """OUTPUT_HORIZON=y.shp beside a read-only y.dbf, which QGIS deletes with the shapefile's other files
    before it writes one: refused before the render, naming the parameter, the file and the fix, and kept."""
    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    dbf = tmp_path / "y.dbf"
    dbf.write_bytes(b"the user's own")
    dbf.chmod(0o444)
    result = run([f"DEM={dem}", f"OBSERVER={terrain.point_arg(*terrain.OBSERVER, terrain.EPSG)}", "AZIMUTH=0",
                  "IMAGE_WIDTH=120", f"OUTPUT_VIEW={tmp_path / 'view.tif'}", f"OUTPUT_HORIZON={tmp_path / 'y.shp'}"])
    text = result.stdout + result.stderr
    assert result.returncode != 0, text[-3000:]
    assert (f"OUTPUT_HORIZON: {dbf}, which QGIS replaces when it writes {tmp_path / 'y.shp'}, is read-only; make "
            "it writable (chmod u+w) or choose another file") in text, text[-3000:]
    assert "Traceback" not in text
    assert dbf.read_bytes() == b"the user's own" and (dbf.stat().st_mode & 0o777) == 0o444
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ridge.tif", "y.dbf"]


def test_a_renders_distance_raster_given_as_the_dem_is_refused_by_name(tmp_path):
    import perspective_relief as pr

    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    made = pr.render(str(dem), terrain.OBSERVER, azimuth=0.0, image_width=80)
    distance = pr.save(made, distance=str(tmp_path / "distance.tif"))["distance"]
    result = run([f"DEM={distance}", f"OBSERVER={terrain.point_arg(*terrain.OBSERVER, terrain.EPSG)}", "AZIMUTH=0",
                  "IMAGE_WIDTH=80", f"OUTPUT_VIEW={tmp_path / 'view.tif'}"])
    text = result.stdout + result.stderr
    assert result.returncode != 0, text[-3000:]
    assert "DEM: " in text and "is in a view's film CRS" in text and "give the DEM itself" in text, text[-3000:]
    assert "Traceback" not in text, text[-3000:]
    assert not (tmp_path / "view.tif").exists()


def test_a_target_in_degrees_without_its_crs_is_refused_without_a_traceback(tmp_path):
    dem = terrain.ridge_dem(tmp_path / "ridge.tif")
    lon, lat = terrain.lonlat(terrain.TARGET)
    result = run([f"DEM={dem}", f"OBSERVER={terrain.lonlat_arg(terrain.OBSERVER)}", f"TARGET={lon:.9f},{lat:.9f}",
                  "IMAGE_WIDTH=80", f"OUTPUT_VIEW={tmp_path / 'view.tif'}"])
    text = result.stdout + result.stderr
    assert result.returncode != 0, text[-3000:]
    assert "TARGET: (" in text and f"give it with its CRS ({lon:.10g},{lat:.10g} [EPSG:4326])" in text, text[-3000:]
    assert "Traceback" not in text and not (tmp_path / "view.tif").exists(), text[-3000:]
