"""``pr.save`` as a Python caller meets it: a missing folder is made (as the
Processing algorithm makes it), every output carries the film CRS, the distance
its unit; ``pr.render`` warns of a mostly empty view."""
import os

import numpy as np
import pytest
from osgeo import gdal

import perspective_relief as pr
from tests.rasters import write_geotiff

GEOTRANSFORM = (500000.0, 30.0, 0.0, 4400000.0, 0.0, -30.0)
OBSERVER = (501800.0, 4398500.0)


def hills(tmp_path):
    z = np.fromfunction(lambda r, c: 100.0 + 30.0 * np.sin(c / 9.0) + 2.0 * r, (120, 120)).astype(np.float32)
    return str(write_geotiff(tmp_path / "hills.tif", z, GEOTRANSFORM, 32635))


def test_save_makes_a_missing_folder_and_writes_the_film_crs(tmp_path):
    # 1 km, short of the DEM's north edge (1.5 km north): a view with nothing to warn of.
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=90, max_distance=1000.0)
    folder = tmp_path / "new" / "folder"
    written = pr.save(result, view=folder / "view.tif", distance=folder / "distance.tif",
                      classes=folder / "classes.tif")
    assert sorted(written) == ["classes", "distance", "view"]
    for path in written.values():
        dataset = gdal.Open(path)
        srs = dataset.GetSpatialRef()
        assert srs.IsLocal() and srs.GetLinearUnits() == 0.001 and srs.GetName() == result.metadata["FILM_CRS"]
    distance = gdal.Open(written["distance"])
    assert distance.GetRasterBand(1).GetUnitType() == "m"
    assert not result.warnings and "WARNINGS" not in result.metadata


def test_save_names_the_output_whose_folder_cannot_be_made(tmp_path):
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=30, outputs=("view",))
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    try:
        pr.save(result, view=blocker / "sub" / "view.tif")
    except pr.ParameterError as error:
        assert error.parameter == "OUTPUT_VIEW" and "cannot create the folder" in str(error)
    else:
        raise AssertionError("a folder under a file was made")


def test_render_warns_of_a_reach_that_ends_before_the_ground(tmp_path):
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=60, max_distance=1.0)
    assert len(result.warnings) == 1 and result.warnings[0].startswith("MAX_DISTANCE: the view ends 1 m")
    assert result.metadata["WARNINGS"] == result.warnings[0]
    assert result.metadata["GROUND_PIXELS_PERCENT"] == "0.00"


def test_render_warns_of_distance_classes_that_the_dem_leaves_empty(tmp_path):
    """A 3.6 km DEM viewed to 200 km: the default classes, 1300 m to 150 km, leave the ground the nearest
    few; the warning says how many and what to give. Breaks of one's own, or a MAX_DISTANCE about the
    DEM's, say nothing; the classes the image holds are those the warning counts."""
    dem = hills(tmp_path)

    def classes_warnings(result):  # the DEM's edge, 1.5 km north, is warned of too (test_dem_edge.py)
        return [w for w in result.warnings if not w.startswith("DEM: in ")]

    far = pr.render(dem, OBSERVER, azimuth=0.0, image_width=60, max_distance=200000.0)
    shown = 1 + sum(b < far.reach for b in far.breaks)
    assert classes_warnings(far) == [f"MAX_DISTANCE: 200000 m reaches far beyond the DEM, which ends {far.reach:.0f} m from the "
                            f"observer, and the distance classes grow to MAX_DISTANCE: the ground takes only the "
                            f"nearest {shown} of 16; give MAX_DISTANCE about {float(f'{far.reach:.2g}'):g}, or "
                            "DISTANCE_BREAKS"]
    assert shown <= 4 and far.classes[(far.classes >= 1) & (far.classes <= 16)].max() <= shown
    own = pr.render(dem, OBSERVER, azimuth=0.0, image_width=60, max_distance=200000.0,
                    distance_breaks=[100.0 * (k + 1) for k in range(15)])
    assert classes_warnings(own) == []
    chosen = ",".join(f"{b:g}" for b in far.breaks)  # the defaults' values, given: the user's own choice
    assert classes_warnings(pr.render(dem, OBSERVER, azimuth=0.0, image_width=60, max_distance=200000.0,
                                      distance_breaks=chosen)) == []
    assert classes_warnings(pr.render(dem, OBSERVER, azimuth=0.0, image_width=60, max_distance=far.reach)) == []


def test_every_codec_writes_the_outputs_bit_for_bit(tmp_path, monkeypatch):
    """Each PERSPECTIVE_COMPRESSION writes what the render holds, unchanged: float bands with
    horizontal differencing of their bits (PREDICTOR=2) lose nothing, NaN sky included."""
    from perspective_relief import raster_io
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=120)
    assert np.isnan(result.distance).any() and np.isfinite(result.distance).any()
    awkward = np.array([[0.0, -0.0, np.inf, -np.inf], [np.nan, 1e-45, 3.4e38, 1234.5678]], dtype=np.float32)
    for codec in ("zstd", "deflate", "lzw", "none"):
        monkeypatch.setenv("PERSPECTIVE_COMPRESSION", codec)
        # the codec's TIFF name (zstd falls back to DEFLATE on a GDAL without libzstd)
        tiff_name = next((o.split("=")[1] for o in raster_io.write_options() if o.startswith("COMPRESS=")), None)
        assert codec == "none" or tiff_name in ("ZSTD", "DEFLATE", "LZW")
        # compression workers for float bands only: byte bands compress on the writing thread alone
        workers = f"NUM_THREADS={raster_io.compression_threads()}"
        assert (workers in raster_io.write_options(np.float32)) == (codec != "none")
        assert not any(o.startswith("NUM_THREADS") for o in raster_io.write_options(np.uint8))
        folder = tmp_path / codec
        written = pr.save(result, view=folder / "view.tif", distance=folder / "distance.tif",
                          classes=folder / "classes.tif")
        for name, path in written.items():
            dataset = gdal.Open(path)
            np.testing.assert_array_equal(dataset.ReadAsArray(), getattr(result, name), err_msg=f"{codec} {name}")
            assert dataset.GetMetadataItem("COMPRESSION", "IMAGE_STRUCTURE") == tiff_name
            predictor = dataset.GetMetadataItem("PREDICTOR", "IMAGE_STRUCTURE")
            float_band = name == "distance" and tiff_name is not None
            assert predictor == ("2" if float_band else None), (codec, name, predictor)
        odd = raster_io.write_geotiff(str(folder / "awkward.tif"), awkward)
        back = gdal.Open(odd).ReadAsArray()
        assert back.tobytes() == awkward.tobytes(), codec  # -0.0 and the NaN's bits too


def test_an_unknown_codec_is_refused_by_name(tmp_path, monkeypatch):
    from perspective_relief import raster_io
    monkeypatch.setenv("PERSPECTIVE_COMPRESSION", "jpeg")
    try:
        raster_io.write_geotiff(str(tmp_path / "x.tif"), np.zeros((2, 2), np.float32))
    except raster_io.RasterError as error:
        assert ("PERSPECTIVE_COMPRESSION (an environment variable) must be one of zstd, deflate, lzw, none; got "
                "'jpeg': set it to one of them, or unset it for zstd") in str(error)
    else:
        raise AssertionError("an unknown codec was accepted")
    assert not list(tmp_path.iterdir())


def test_the_distance_carries_its_statistics(tmp_path):
    """The distance GeoTIFF holds GDAL's statistics of its finite distances, so that GIS take them
    instead of scanning it: least and greatest exact, the rest over a sample, marked approximate,
    which GDAL hands to whoever accepts approximate statistics and recomputes for whoever does not."""
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=900)
    path = pr.save(result, distance=tmp_path / "distance.tif")["distance"]
    finite = result.distance[np.isfinite(result.distance)]
    dataset = gdal.Open(path)  # held: a band outlives its dataset only as a dangling pointer
    band = dataset.GetRasterBand(1)
    metadata = band.GetMetadata()
    # GDAL keeps 14 significant digits: the float32 distances exactly
    assert np.float32(metadata["STATISTICS_MINIMUM"]) == finite.min()
    assert np.float32(metadata["STATISTICS_MAXIMUM"]) == finite.max()
    assert metadata["STATISTICS_APPROXIMATE"] == "YES"  # 900 x 600 pixels, beyond the sample
    assert float(metadata["STATISTICS_MEAN"]) == pytest.approx(finite.mean(), rel=0.01)
    assert float(metadata["STATISTICS_STDDEV"]) == pytest.approx(finite.std(), rel=0.02)
    assert float(metadata["STATISTICS_VALID_PERCENT"]) == pytest.approx(100.0 * finite.size / result.distance.size,
                                                                       abs=0.5)
    minimum, maximum, mean, _ = band.GetStatistics(True, False)  # approximate accepted: ours, not a scan
    assert (np.float32(minimum), np.float32(maximum)) == (finite.min(), finite.max())
    assert mean == float(metadata["STATISTICS_MEAN"])
    exact = band.ComputeStatistics(False)
    assert exact[0] == finite.min() and exact[2] == pytest.approx(finite.mean(), rel=1e-6)
    dataset = band = None
    assert np.float32(pr.raster_io.read_statistics(path).maximum) == finite.max()
    # Saved again after the caller changed the distances, the file carries theirs
    result.distance[result.distance > np.median(finite)] = np.nan
    again = pr.save(result, distance=tmp_path / "distance_near.tif")["distance"]
    assert np.float32(pr.raster_io.read_statistics(again).maximum) == np.nanmax(result.distance) < finite.max()
    assert pr.raster_io.read_statistics(hills(tmp_path)) is None  # a DEM without statistics


def test_a_folder_that_cannot_be_made_is_refused_before_any_is_made(tmp_path):
    """Two outputs, the second's folder under a link to nothing (makedirs finds the link there): refused,
    naming the second output, and the first one's new folder is not made either."""
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=60)
    os.symlink(tmp_path / "gone", tmp_path / "dangling")
    with pytest.raises(pr.ParameterError, match=r"^OUTPUT_DISTANCE: cannot create the folder .*dangling/sub "
                                                r"\(a link to a folder that does not exist\); choose another place$"):
        pr.save(result, view=tmp_path / "new" / "deeper" / "view.tif",
                distance=tmp_path / "dangling" / "sub" / "distance.tif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "hills.tif"]


def test_folders_made_for_outputs_go_when_a_later_one_cannot_be_made(tmp_path):
    """A folder that the checks pass and the system still refuses (one under /sys, whose permissions root
    passes): the folders made for the outputs before it are removed, and the error names its output."""
    result = pr.render(hills(tmp_path), OBSERVER, azimuth=0.0, image_width=60)
    with pytest.raises(pr.ParameterError, match=r"^OUTPUT_DISTANCE: cannot create the folder /sys/perspective-relief-"
                                                r"test \((Operation not permitted|Permission denied)\); choose another "
                                                r"place$"):
        pr.save(result, view=tmp_path / "first" / "a" / "view.tif",
                distance="/sys/perspective-relief-test/distance.tif")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hills.tif"]
