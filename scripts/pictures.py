"""The README's visual-impact pictures, made through the shipped models on
matplotlib's Jacksboro sample DEM (see ``perspective_relief.sample_data``).

Run by ``make pictures`` after ``make plugin``. Writes ``docs/wind_farm_wireline.png``
(six turbines on and behind the mountain front, drawn into the 75 mm view by
``wind_farm_wireline.model3``) and ``docs/terrain_change.png`` (a spoil heap on
the valley floor and a quarry cut into the front, compared by
``terrain_change.model3``) and ``docs/footprint.png`` (the cells the view sees and its horizon,
on the map, in the styles the render writes); the rasters behind them go to ``build/pictures/``.
"""
import os
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from scripts import qgis_env  # noqa: E402 - the repository root must be on sys.path first

sys.path.insert(0, str(qgis_env.PLUGIN_DIR))
OUT = REPO / "build" / "pictures"
DOCS = REPO / "docs"

# Turbines: a row of three on the mountain front's crest around the target, 500 m apart
# across the line of sight, and three 250 m to 900 m behind it (T4 shows its blade tips only). Hub 90 m,
# rotor 130 m.
TURBINE_OFFSETS = [(-250.0, 0.0), (250.0, 0.0), (750.0, 0.0), (0.0, 300.0), (-1000.0, 250.0), (1250.0, 900.0)]
HUB, ROTOR = 90.0, 130.0
# Terrain change: a spoil heap 50 m high and 800 m across on the valley floor, 2.5 km out
# along the view; a quarry 90 m deep and 700 m across cut into the crest of the front.
HEAP = {"along": 2500.0, "across": -500.0, "height": 50.0, "radius": 400.0}
QUARRY = {"along": 6000.0, "across": 500.0, "depth": 90.0, "radius": 350.0}


def _offset(origin_lonlat, azimuth, along, across):
    """(lon, lat) of the point `along` metres toward `azimuth` from origin, then `across` to its right."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    lon, lat, _ = geod.fwd(origin_lonlat[0], origin_lonlat[1], azimuth, along)
    if across:
        lon, lat, _ = geod.fwd(lon, lat, azimuth + 90.0, across)
    return lon, lat


def _bump(dem_path, out_path, features):
    """Write `dem_path` plus smooth bumps (positive: heaps, negative: cuts) to `out_path`."""
    from osgeo import gdal
    from pyproj import Geod

    from perspective_relief import raster_io

    info = raster_io.describe(str(dem_path))
    z = raster_io.read_window(str(dem_path), 1, raster_io.Window(0, 0, info.width, info.height)).astype(np.float64)
    cols, rows = np.meshgrid(np.arange(info.width) + 0.5, np.arange(info.height) + 0.5)
    lon, lat = raster_io.pixel_to_geo(info.geotransform, cols, rows)
    geod = Geod(ellps="WGS84")
    for (clon, clat), height, radius in features:
        _, _, r = geod.inv(np.full(lon.shape, clon), np.full(lat.shape, clat), lon, lat)
        r2 = (r / radius) ** 2
        z += height * np.where(r2 < 1.0, (1.0 - r2) ** 2, 0.0)
    driver = gdal.GetDriverByName("GTiff")
    dataset = driver.Create(str(out_path), info.width, info.height, 1, gdal.GDT_Float32)
    dataset.SetGeoTransform(info.geotransform)
    dataset.SetProjection(info.crs_wkt)
    dataset.GetRasterBand(1).SetNoDataValue(-32768.0)
    dataset.GetRasterBand(1).WriteArray(np.where(np.isfinite(z), z, -32768.0).astype(np.float32))
    dataset = None
    return out_path


def _rgb(path):
    from osgeo import gdal

    dataset = gdal.Open(str(path))
    if dataset.RasterCount >= 3:
        return np.dstack([dataset.GetRasterBand(b).ReadAsArray() for b in (1, 2, 3)])
    from perspective_relief import raster_io

    colors = raster_io.read_colors(str(path))
    return colors[dataset.GetRasterBand(1).ReadAsArray()]


def _point(lonlat):
    return f"{lonlat[0]!r},{lonlat[1]!r} [EPSG:4326]"


def wind_farm(dem, observer, target, azimuth):
    from qgis.core import QgsFeature, QgsGeometry, QgsPointXY, QgsProcessingModelAlgorithm, QgsVectorLayer

    import matplotlib
    import processing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pyproj import Geod

    reach = Geod(ellps="WGS84").inv(*observer, *target)[2]
    layer = QgsVectorLayer("Point?crs=EPSG:4326&field=name:string&field=hub:double&field=rotor:double",
                           "turbines", "memory")
    features = []
    for number, (across, behind) in enumerate(TURBINE_OFFSETS):
        lon, lat = _offset(observer, azimuth, reach + behind, across)
        feature = QgsFeature(layer.fields())
        feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(lon, lat)))
        feature.setAttributes([f"T{number + 1}", HUB, ROTOR])
        features.append(feature)
    layer.dataProvider().addFeatures(features)
    model = QgsProcessingModelAlgorithm()
    model.fromFile(str(qgis_env.PLUGIN_DIR / "perspective_relief" / "models" / "wind_farm_wireline.model3"))
    results = processing.run(model, {
        "DEM": str(dem), "OBSERVER": _point(observer), "TARGET": _point(target), "TURBINES": layer,
        "HUB_HEIGHT_FIELD": "hub", "ROTOR_DIAMETER_FIELD": "rotor", "LABEL_FIELD": "name",
        "FOCAL_LENGTH": 75.0, "IMAGE_WIDTH": 1600, "MAX_DISTANCE": 15000.0,
        "render:OUTPUT_VIEW": str(OUT / "wind_view.tif"), "render:OUTPUT_DISTANCE": str(OUT / "wind_distance.tif"),
        "overlay:OUTPUT_LINES": str(OUT / "wind_lines.gpkg"), "overlay:OUTPUT_POINTS": str(OUT / "wind_points.gpkg"),
        "overlay:OUTPUT_IMAGE": str(OUT / "wind_image.tif")})
    image = _rgb(results["overlay:OUTPUT_IMAGE"])  # the printed image as the model writes it, its labels in
    height, width = image.shape[:2]
    figure = plt.figure(figsize=(width / 200.0, height / 200.0), dpi=200)
    axes = figure.add_axes([0, 0, 1, 1])
    axes.imshow(image, interpolation="lanczos")
    axes.set_axis_off()
    png = DOCS / "wind_farm_wireline.png"
    figure.savefig(png, dpi=200)
    plt.close(figure)
    return png, results


def terrain_change(dem, observer, target, azimuth):
    from qgis.core import QgsProcessingModelAlgorithm

    import matplotlib
    import processing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from perspective_relief import terrain_change as change

    heap = _offset(observer, azimuth, HEAP["along"], HEAP["across"])
    quarry = _offset(observer, azimuth, QUARRY["along"], QUARRY["across"])
    proposed = _bump(dem, OUT / "jacksboro_proposed.tif", [(heap, HEAP["height"], HEAP["radius"]),
                                                          (quarry, -QUARRY["depth"], QUARRY["radius"])])
    model = QgsProcessingModelAlgorithm()
    model.fromFile(str(qgis_env.PLUGIN_DIR / "perspective_relief" / "models" / "terrain_change.model3"))
    results = processing.run(model, {
        "EXISTING_DEM": str(dem), "PROPOSED_DEM": str(proposed), "OBSERVER": _point(observer),
        "TARGET": _point(target), "IMAGE_WIDTH": 1200, "MAX_DISTANCE": 15000.0, "TOLERANCE": 1.0,
        "compare:OUTPUT_CHANGE": str(OUT / "change.tif"), "compare:OUTPUT_SUMMARY": str(OUT / "change_summary.csv"),
        "existing:OUTPUT_VIEW": str(OUT / "existing_view.tif"),
        "proposed:OUTPUT_VIEW": str(OUT / "proposed_view.tif")})
    from osgeo import gdal

    classes = gdal.Open(results["compare:OUTPUT_CHANGE"]).ReadAsArray()
    existing = _rgb(results["existing:OUTPUT_VIEW"])
    proposed_view = _rgb(results["proposed:OUTPUT_VIEW"])
    overlay = proposed_view.astype(np.float64)
    colors = np.array([change.CLASS_COLORS[v] for v in range(5)], dtype=np.float64)
    changed = classes > 0
    overlay[changed] = 0.35 * overlay[changed] + 0.65 * colors[classes[changed]]
    summary = results["CHILD_RESULTS"]["compare"]
    # show the band of the image that holds the skyline and the changes
    rows = np.flatnonzero(changed.any(axis=1))
    first = max(0, int(rows.min()) - 120)
    last = min(classes.shape[0], int(rows.max()) + 120)
    existing, overlay = existing[first:last], overlay[first:last]
    height, width = existing.shape[:2]
    figure, axes = plt.subplots(2, 1, figsize=(width / 200.0, 2 * height / 200.0 + 0.45), dpi=200)
    for ax, picture, title in ((axes[0], existing, "existing terrain"),
                               (axes[1], overlay.astype(np.uint8), "proposed terrain, changes coloured")):
        ax.imshow(picture, interpolation="lanczos")
        ax.set_axis_off()
        ax.set_title(title, fontsize=6, pad=2)
    handles = [Patch(color=np.array(change.CLASS_COLORS[v]) / 255.0, label=change.CLASS_LABELS[v])
               for v in (1, 2, 3, 4)]
    axes[1].legend(handles=handles, loc="lower right", fontsize=4.5, framealpha=0.85)
    figure.text(0.5, 0.005, f"changed {100 * summary['CHANGED_SHARE']:.2f} % of the image "
                            f"({summary['CHANGED_SOLID_ANGLE_DEG2']:.2f} square degrees); skyline moved in "
                            f"{summary['SKYLINE_COLUMNS_MOVED']} columns, up to {summary['SKYLINE_MAX_RISE_DEG']:.2f} "
                            f"deg up and {summary['SKYLINE_MAX_FALL_DEG']:.2f} deg down",
                ha="center", va="bottom", fontsize=5)
    figure.subplots_adjust(left=0.0, right=1.0, top=0.95, bottom=0.06, hspace=0.12)
    png = DOCS / "terrain_change.png"
    figure.savefig(png, dpi=200)
    plt.close(figure)
    return png, results


def footprint_map(dem, observer, target):
    """The footprint and the horizon of the view from the observer, on the DEM's hillshade, drawn
    by QGIS with the styles the render writes (docs/footprint.png)."""
    from osgeo import gdal
    from qgis.core import (QgsCoordinateReferenceSystem, QgsCoordinateTransform, QgsFeature, QgsGeometry,
                           QgsMapRendererParallelJob, QgsMapSettings, QgsMarkerSymbol, QgsPointXY, QgsProject,
                           QgsRasterLayer, QgsSingleSymbolRenderer, QgsVectorLayer)
    from qgis.PyQt.QtCore import QSize
    from qgis.PyQt.QtGui import QColor

    import matplotlib
    import processing

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch
    from xml.etree import ElementTree

    results = processing.run("perspective:render", {
        "DEM": str(dem), "OBSERVER": _point(observer), "TARGET": _point(target), "IMAGE_WIDTH": 1200,
        "MAX_DISTANCE": 15000.0, "OUTPUT_FOOTPRINT": str(OUT / "footprint.tif"),
        "OUTPUT_HORIZON": str(OUT / "horizon.gpkg")})
    relief = str(OUT / "footprint_relief.tif")
    gdal.DEMProcessing(relief, str(dem), "hillshade", scale=111120.0, zFactor=2.0)
    relief_layer = QgsRasterLayer(relief, "relief")
    footprint = QgsRasterLayer(results["OUTPUT_FOOTPRINT"], "footprint")
    footprint.loadNamedStyle(str(OUT / "footprint.qml"))
    horizon = QgsVectorLayer(results["OUTPUT_HORIZON"], "horizon", "ogr")
    # small dots of one colour at this map's scale, over the style the layer carries in its file
    horizon.setRenderer(QgsSingleSymbolRenderer(QgsMarkerSymbol.createSimple({"name": "circle", "color": "#d7301f",
                                                                              "outline_style": "no", "size": "0.6"})))
    eye = QgsVectorLayer("Point?crs=EPSG:4326", "observer", "memory")
    feature = QgsFeature()
    feature.setGeometry(QgsGeometry.fromPointXY(QgsPointXY(*observer)))
    eye.dataProvider().addFeatures([feature])
    eye.renderer().setSymbol(QgsMarkerSymbol.createSimple({"name": "star", "color": "#ffd92f",
                                                           "outline_color": "black", "size": "4"}))
    utm = QgsCoordinateReferenceSystem(f"EPSG:{32600 + int((observer[0] + 180.0) // 6) + 1}")  # a map without stretch
    to_utm = QgsCoordinateTransform(footprint.crs(), utm, QgsProject.instance())
    extent = to_utm.transformBoundingBox(footprint.extent())
    extent.combineExtentWith(to_utm.transformBoundingBox(horizon.extent()))
    extent.scale(1.05)
    settings = QgsMapSettings()
    settings.setLayers([eye, horizon, footprint, relief_layer])
    settings.setDestinationCrs(utm)
    settings.setTransformContext(QgsProject.instance().transformContext())
    settings.setExtent(extent)
    width = 1400
    settings.setOutputSize(QSize(width, int(width * extent.height() / extent.width())))
    settings.setBackgroundColor(QColor("white"))
    job = QgsMapRendererParallelJob(settings)
    job.start()
    job.waitForFinished()
    map_png = OUT / "footprint_map.png"
    job.renderedImage().save(str(map_png))
    image = plt.imread(str(map_png))
    entries = list(ElementTree.parse(OUT / "footprint.qml").iter("paletteEntry"))
    figure = plt.figure(figsize=(image.shape[1] / 200.0 + 1.6, image.shape[0] / 200.0), dpi=200)
    axes = figure.add_axes([0, 0, image.shape[1] / (image.shape[1] + 320.0), 1])
    axes.imshow(image, interpolation="lanczos")
    axes.set_axis_off()
    handles = [Patch(facecolor=entry.get("color"), alpha=int(entry.get("alpha")) / 255.0, label=entry.get("label"))
               for entry in entries]
    handles.append(plt.Line2D([], [], marker="o", linestyle="", color="#d7301f", markersize=3, label="horizon"))
    handles.append(plt.Line2D([], [], marker="*", linestyle="", color="#ffd92f", markeredgecolor="black",
                              markersize=6, label="observer"))
    figure.legend(handles=handles, loc="center right", fontsize=5, frameon=False, title="seen at", title_fontsize=6)
    png = DOCS / "footprint.png"
    figure.savefig(png, dpi=200)
    plt.close(figure)
    return png, results


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    DOCS.mkdir(parents=True, exist_ok=True)
    app, provider = qgis_env.start_qgis()
    try:
        from pyproj import Geod

        from perspective_relief import sample_data

        dem = Path(sample_data.jacksboro_geotiff(OUT / "jacksboro_srtm3.tif"))
        observer, target = sample_data.sample_observer()
        azimuth = Geod(ellps="WGS84").inv(*observer, *target)[0] % 360.0
        png, results = wind_farm(dem, observer, target, azimuth)
        print(f"wind farm wireline: {png}")
        png, results = terrain_change(dem, observer, target, azimuth)
        print(f"terrain change:     {png}")
        png, results = footprint_map(dem, observer, target)
        print(f"footprint:          {png}")
    finally:
        qgis_env.stop_qgis(app, provider)
    return 0


if __name__ == "__main__":
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.exit(main())
