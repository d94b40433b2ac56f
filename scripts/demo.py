"""Render the Jacksboro sample DEM with the built plugin, through qgis_process.

Run by ``make demo`` after ``make plugin``. Writes into ``build/demo/``:
``jacksboro_srtm3.tif`` (the DEM), ``view.tif``, ``distance.tif``, ``classes.tif``
(the three outputs of ``perspective:render``) and ``view.png`` (the view in RGB),
then prints the paths of the view image and the three outputs.
"""
import importlib.util
import json
import sys
from pathlib import Path

from osgeo import gdal

REPO = Path(__file__).resolve().parents[1]
OUTPUTS = ("OUTPUT_VIEW", "OUTPUT_DISTANCE", "OUTPUT_CLASSES")


def _load(name, path):
    """Import the module at ``path`` as ``name`` without importing its package."""
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


qgis_env = _load("qgis_env", REPO / "scripts" / "qgis_env.py")
sample_data = _load(
    "perspective_relief_sample_data",
    qgis_env.PLUGIN_DIR / "perspective_relief" / "sample_data.py",
)


def point_argument(lonlat):
    """Format a ``(lon, lat)`` pair as a qgis_process point value in EPSG:4326."""
    lon, lat = lonlat
    return f"{lon!r},{lat!r} [EPSG:4326]"


def fail(message, result=None):
    """Print ``message`` and, when given, qgis_process's output to stderr, then exit 1."""
    print(f"demo: {message}", file=sys.stderr)
    if result is not None:
        if result.stderr.strip():
            print("--- qgis_process stderr ---", file=sys.stderr)
            print(result.stderr.rstrip(), file=sys.stderr)
        if result.stdout.strip():
            print("--- qgis_process stdout ---", file=sys.stderr)
            print(result.stdout.rstrip(), file=sys.stderr)
    sys.exit(1)


def render(dem, observer, azimuth, observer_height, focal_length, out_dir):
    """Run ``perspective:render`` on ``dem`` and return the paths of its three outputs."""
    requested = {
        "OUTPUT_VIEW": out_dir / "view.tif",
        "OUTPUT_DISTANCE": out_dir / "distance.tif",
        "OUTPUT_CLASSES": out_dir / "classes.tif",
    }
    args = [
        "--json", "run", "perspective:render", "--",
        f"DEM={dem}",
        f"OBSERVER={point_argument(observer)}",
        f"AZIMUTH={azimuth!r}",
        f"OBSERVER_HEIGHT={observer_height!r}",
        f"FOCAL_LENGTH={focal_length!r}",
        *(f"{key}={path}" for key, path in requested.items()),
    ]
    result = qgis_env.run_qgis_process(args, timeout=1800)
    if result.returncode != 0:
        fail(f"qgis_process exited with {result.returncode}", result)
    try:
        results = json.loads(result.stdout)["results"]
    except (ValueError, KeyError, TypeError):
        fail("qgis_process did not print JSON with a 'results' object", result)
    paths = {}
    for key in OUTPUTS:
        value = results.get(key)
        if not value:
            fail(f"qgis_process reported no {key}", result)
        path = Path(value)
        if not path.is_file():
            fail(f"{key} was reported as {path}, which does not exist", result)
        paths[key] = path
    return paths


def view_png(view_tif, png):
    """Write the paletted single-band view ``view_tif`` as an RGB PNG at ``png``."""
    gdal.SetConfigOption("GDAL_PAM_ENABLED", "NO")
    dataset = gdal.Translate(str(png), str(view_tif), format="PNG", rgbExpand="rgb")
    if dataset is None:
        fail(f"GDAL could not write {png}: {gdal.GetLastErrorMsg()}")
    dataset = None
    return png


def main():
    """Convert the sample, render it, write the PNG and print the output paths."""
    out_dir = REPO / "build" / "demo"
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        dem = Path(sample_data.jacksboro_geotiff(out_dir / "jacksboro_srtm3.tif"))
    except FileNotFoundError as error:
        fail(str(error))
    observer, azimuth, observer_height, focal_length = sample_data.demo_view()
    outputs = render(dem, observer, azimuth, observer_height, focal_length, out_dir)
    png = view_png(outputs["OUTPUT_VIEW"], out_dir / "view.png")
    for label, path in (
        ("view image", png),
        ("view raster", outputs["OUTPUT_VIEW"]),
        ("distance raster", outputs["OUTPUT_DISTANCE"]),
        ("distance classes", outputs["OUTPUT_CLASSES"]),
    ):
        print(f"{label + ':':18}{path}")


if __name__ == "__main__":
    main()
