"""Peers of the engine on the same view: GRASS r.horizon, POV-Ray and GRASS m.nviz.image.

All three get the DEM in a metric CRS: the Lefka Ori SRTM1 resampled to 30 m in
UTM 35N (the analytic DEM when the shared data are absent), with the observer
snapped to a cell centre, so that every tool starts from the same ground height.

- r.horizon (point mode) gives the horizon elevation angle per azimuth. It has
  no observer height, so the observer's cell is raised by the eye height. Its
  earth curvature is the drop d^2 / 2R with R = 6371 km and no refraction (it
  has no option for either), so our renders for it use refraction 0.
- POV-Ray renders a ``height_field`` of the DEM draped with its hillshade, from
  the same camera; it has no earth curvature, so our renders for it use none.
- m.nviz.image is tried under xvfb-run and its image checked for content.
"""
from __future__ import annotations

import math
import os
import shutil
import statistics
import subprocess
import time

import numpy as np
import pyproj
from osgeo import gdal

from bench import scenes
from bench.timing import timed_render

gdal.UseExceptions()

BACKGROUND = (213, 229, 244)      # POV-Ray's rgb <0.667, 0.784, 0.902> after gamma encoding (tool notes)
GRASS_EARTH_RADIUS = 6371000.0    # r.horizon's EARTHRADIUS
HORIZON_STEP = 0.01               # r.horizon azimuth step for the comparison, degrees


def visible_on_window(dem: str, viewshed: str, window) -> np.ndarray:
    """A peer's viewshed raster (gdal_viewshed crops its output to the cells it reached; r.viewshed
    writes the whole region) as booleans, visible where > 0, on `window` of `dem`'s grid
    (raster_io.Window: xoff, yoff, xsize, ysize); cells the peer did not cover are not visible."""
    source = gdal.Open(dem)
    g0 = source.GetGeoTransform()
    shed = gdal.Open(viewshed)
    g1 = shed.GetGeoTransform()
    values = shed.GetRasterBand(1).ReadAsArray()
    full = np.zeros((source.RasterYSize, source.RasterXSize), dtype=bool)
    xo, yo = round((g1[0] - g0[0]) / g0[1]), round((g1[3] - g0[3]) / g0[5])
    full[yo:yo + values.shape[0], xo:xo + values.shape[1]] = values > 0
    return full[window.yoff:window.yoff + window.ysize, window.xoff:window.xoff + window.xsize]


def _run(command, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(command, capture_output=True, text=True, **kwargs)


def available() -> dict:
    """Which peer programs are installed: {'grass': bool, 'povray': bool, 'xvfb-run': bool}."""
    return {name: shutil.which(name) is not None for name in ("grass", "povray", "xvfb-run")}


def setup(folder: str, observer_lonlat=None, azimuth=None) -> dict:
    """The peers' DEM (UTM 35N, 30 m), its array and grid, and the observer at a cell centre.

    Uses the Lefka Ori summit view when the shared DEM exists (or the observer and
    azimuth given, on that DEM), else the analytic scene.
    """
    lefka = scenes.lefka_ori_path()
    if lefka:
        dem = scenes.warp_to_utm(lefka, os.path.join(folder, "peers_lefka_utm35n_30m.tif"), 30.0)
        summit = scenes.lefka_summit(dem)
        lon, lat = observer_lonlat or summit.observer
        x, y = pyproj.Transformer.from_crs("EPSG:4326", scenes.UTM_35N, always_xy=True).transform(lon, lat)
        azimuth = summit.azimuth if azimuth is None else azimuth
        max_distance = 15000.0
        where = "lefka_summit" if observer_lonlat is None else f"{lon:.4f} E, {lat:.4f} N"
        name = f"{where} (UTM 35N, 30 m)"
    else:
        dem = scenes.analytic_dem(folder)
        x, y = 520000.0, 3905000.0
        azimuth, max_distance, name = 0.0, 15000.0, "analytic (UTM 35N, 30 m)"
    dataset = gdal.Open(dem)
    g = dataset.GetGeoTransform()
    band = dataset.GetRasterBand(1)
    heights = band.ReadAsArray().astype(np.float64)
    nodata = band.GetNoDataValue()
    valid = np.isfinite(heights) if nodata is None else np.isfinite(heights) & (heights != nodata)
    col, row = int((x - g[0]) / g[1]), int((y - g[3]) / g[5])
    centre = (g[0] + (col + 0.5) * g[1], g[3] + (row + 0.5) * g[5])
    return dict(dem=dem, name=name, heights=heights, valid=valid, geotransform=g, cell=g[1], row=row, col=col,
                observer=centre, azimuth=azimuth, max_distance=max_distance)


def grid_azimuth(true_azimuth: float, x: float, y: float, crs: str = scenes.UTM_35N) -> float:
    """Grid bearing (degrees from grid north) of the geodesic leaving (x, y) at `true_azimuth`."""
    to_geo = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    to_grid = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    lon, lat = to_geo.transform(x, y)
    lon2, lat2, _ = pyproj.Geod(ellps="WGS84").fwd(lon, lat, true_azimuth, 100.0)
    x2, y2 = to_grid.transform(lon2, lat2)
    return math.degrees(math.atan2(x2 - x, y2 - y)) % 360.0


def skyline_elevation(result) -> np.ndarray:
    """Elevation angle (degrees) of each column's skyline: atan((H/2 - row) p / sqrt(f^2 + x_c^2))."""
    camera = result.camera
    p, f = camera.pixel_mm, camera.focal_length
    x = (np.arange(camera.image_width) + 0.5 - 0.5 * camera.image_width) * p
    return np.degrees(np.arctan((0.5 * camera.image_height - result.skyline) * p / np.hypot(f, x)))


def elevation_to_row(result, elevation_deg) -> np.ndarray:
    """Continuous image row of an elevation angle (degrees) in each column: the inverse of the above."""
    camera = result.camera
    p, f = camera.pixel_mm, camera.focal_length
    x = (np.arange(camera.image_width) + 0.5 - 0.5 * camera.image_width) * p
    return 0.5 * camera.image_height - np.tan(np.radians(elevation_deg)) * np.hypot(f, x) / p


def peer_at_columns(result, azimuths, elevations) -> np.ndarray:
    """A peer's horizon elevations (degrees, per azimuth) interpolated linearly at our column azimuths."""
    axis = result.camera.azimuth
    relative = (np.asarray(azimuths) - axis + 180.0) % 360.0 - 180.0
    order = np.argsort(relative)
    columns = (result.camera.column_azimuths() - axis + 180.0) % 360.0 - 180.0
    return np.interp(columns, relative[order], np.asarray(elevations)[order])


def compare_columns(result, peer_deg, ours_deg=None) -> dict:
    """RMS, max and mean of (peer - ours) in degrees and in pixels of `result`'s camera.

    `ours_deg` defaults to the elevation of `result`'s skyline. Only columns whose
    skyline lies inside the image (0 < row < H) count.
    """
    ours_deg = skyline_elevation(result) if ours_deg is None else np.asarray(ours_deg)
    inside = (result.skyline > 0.0) & (result.skyline < result.camera.image_height)
    degrees = (np.asarray(peer_deg) - ours_deg)[inside]
    pixels = (elevation_to_row(result, peer_deg) - elevation_to_row(result, ours_deg))[inside]
    return dict(columns=int(inside.sum()), rms_deg=float(np.sqrt(np.mean(degrees ** 2))),
                max_deg=float(np.abs(degrees).max()), mean_deg=float(degrees.mean()),
                rms_px=float(np.sqrt(np.mean(pixels ** 2))), max_px=float(np.abs(pixels).max()),
                mean_px=float(pixels.mean()))


def emulated_horizon(setup_: dict, grid_azimuths_deg, eye: float, step_cells: float, nearest: bool,
                     radius: float) -> np.ndarray:
    """Horizon elevation (degrees) along grid bearings by a straight march in numpy, no refraction.

    ``nearest`` takes the height of the cell holding each sample and the distance
    to that cell's centre, as r.horizon does; otherwise heights are bilinear at
    the sample itself, as the engine does. Used to explain the peers' differences.
    """
    heights, valid = setup_["heights"], setup_["valid"]
    z = np.where(valid, heights, -1e4)
    cell = setup_["cell"]
    rows, cols = z.shape
    r0, c0 = setup_["row"] + 0.5, setup_["col"] + 0.5
    d = np.arange(step_cells, setup_["max_distance"] / cell, step_cells)[None, :] * cell
    bearing = np.radians(np.asarray(grid_azimuths_deg))[:, None]
    col = c0 + d * np.sin(bearing) / cell
    row = r0 - d * np.cos(bearing) / cell
    if nearest:
        ci, ri = np.floor(col).astype(int), np.floor(row).astype(int)
        inside = (ci >= 0) & (ci < cols) & (ri >= 0) & (ri < rows)
        zs = z[np.clip(ri, 0, rows - 1), np.clip(ci, 0, cols - 1)]
        dist = cell * np.hypot(ci + 0.5 - c0, ri + 0.5 - r0)
    else:
        cf, rf = col - 0.5, row - 0.5
        ci, ri = np.floor(cf).astype(int), np.floor(rf).astype(int)
        inside = (ci >= 0) & (ci < cols - 1) & (ri >= 0) & (ri < rows - 1)
        ci, ri = np.clip(ci, 0, cols - 2), np.clip(ri, 0, rows - 2)
        fc, fr = cf - ci, rf - ri
        zs = (z[ri, ci] * (1 - fc) * (1 - fr) + z[ri, ci + 1] * fc * (1 - fr)
              + z[ri + 1, ci] * (1 - fc) * fr + z[ri + 1, ci + 1] * fc * fr)
        dist = np.broadcast_to(d, zs.shape)
    dist = np.maximum(dist, 0.5 * cell)
    tangent = np.where(inside, (zs - eye - dist ** 2 / (2.0 * radius)) / dist, -np.inf)
    return np.degrees(np.arctan(tangent.max(axis=1)))


def _grass_script(folder: str, lines: list) -> str:
    path = os.path.join(folder, "grass_job.sh")
    with open(path, "w") as script:
        script.write("#!/bin/bash\nset -e\n" + "\n".join(lines) + "\n")
    os.chmod(path, 0o755)
    return path


def _timed_lines(tag: str, command: str) -> list:
    """Shell lines running `command` and printing 'TIME tag start end' (seconds since the epoch)."""
    return ["s=$(date +%s.%N)", command, "e=$(date +%s.%N)", f'echo "TIME {tag} $s $e"']


def _times(stdout: str) -> dict:
    """{tag: seconds} from the 'TIME tag start end' lines of a job's output."""
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0] == "TIME":
            out[parts[1]] = float(parts[3]) - float(parts[2])
    return out


def run_horizon(setup_: dict, folder: str, steps: list, eye_height: float = 1.5) -> dict:
    """r.horizon in point mode for each (tag, azimuth step, distance coefficient); {tag: (azimuths, elevations, s)}.

    The observer's cell is raised by `eye_height` in a copy of the DEM.
    """
    raised = os.path.join(folder, "peers_raised.tif")
    gdal.Translate(raised, setup_["dem"])
    dataset = gdal.Open(raised, gdal.GA_Update)
    band = dataset.GetRasterBand(1)
    r, c = setup_["row"], setup_["col"]
    cell = band.ReadAsArray(c, r, 1, 1)
    band.WriteArray(cell + eye_height, c, r)
    dataset = None
    x, y = setup_["observer"]
    lines = [f"r.in.gdal -o input={raised} output=dem --quiet --overwrite", "g.region raster=dem"]
    for tag, step, distance in steps:
        out = os.path.join(folder, f"horizon_{tag}.csv")
        lines += _timed_lines(tag, f"r.horizon -d -c elevation=dem coordinates={x:.3f},{y:.3f} step={step} "
                                   f"distance={distance} maxdistance={setup_['max_distance']:.0f} file={out} --quiet")
    script = _grass_script(folder, lines)
    done = _run(["grass", "--tmp-location", scenes.UTM_35N, "--exec", script])
    if done.returncode != 0:
        raise RuntimeError(f"GRASS failed: {done.stderr[-500:]}")
    seconds = _times(done.stdout)
    out = {}
    for tag, _, _ in steps:
        table = np.loadtxt(os.path.join(folder, f"horizon_{tag}.csv"), delimiter=",", skiprows=1, ndmin=2)
        out[tag] = (table[:, 0], table[:, 1], seconds[tag])
    return out


def povray_inputs(setup_: dict, folder: str, light_azimuth: float) -> dict:
    """Write the 16-bit height PNG and the RGB hillshade PNG that POV-Ray reads; return their facts.

    Nodata cells become the lowest valid height. The hillshade is written as
    RGB because POV-Ray 3.7.0.10 crashes parsing an 8-bit grey PNG image_map.
    """
    heights = np.where(setup_["valid"], setup_["heights"], np.nan)
    low, high = float(np.nanmin(heights)), float(np.nanmax(heights))
    levels = np.round((np.nan_to_num(heights, nan=low) - low) / (high - low) * 65535.0).astype(np.uint16)
    rows, cols = levels.shape
    memory = gdal.GetDriverByName("MEM").Create("", cols, rows, 1, gdal.GDT_UInt16)
    memory.GetRasterBand(1).WriteArray(levels)
    height_png = os.path.join(folder, "pov_heights.png")
    gdal.GetDriverByName("PNG").CreateCopy(height_png, memory)
    shade = gdal.DEMProcessing("/vsimem/pov_shade.tif", setup_["dem"], "hillshade", azimuth=light_azimuth,
                               altitude=45.0, computeEdges=True)
    shade_png = os.path.join(folder, "pov_shade.png")
    gdal.Translate(shade_png, shade, format="PNG", outputType=gdal.GDT_Byte, bandList=[1, 1, 1])
    shade = None
    gdal.Unlink("/vsimem/pov_shade.tif")
    return dict(heights=height_png, shade=shade_png, low=low, high=high, rows=rows, cols=cols)


def povray_scene(setup_: dict, inputs: dict, eye: float, bearing_deg: float, hfov: float, aspect: float) -> str:
    """POV-Ray 3.7 scene: x east, z north, y up, origin at the observer; terrain clipped at max_distance."""
    g, cell = setup_["geotransform"], setup_["cell"]
    rows, cols = inputs["rows"], inputs["cols"]
    ox, oy = setup_["observer"]
    west = g[0] + 0.5 * cell - ox
    south = g[3] - (rows - 0.5) * cell - oy
    a = math.radians(bearing_deg)
    reach = setup_["max_distance"]
    return f"""#version 3.7;
global_settings {{ assumed_gamma 1.0 }}
background {{ rgb <0.667, 0.784, 0.902> }}
camera {{
  perspective
  location <0, {eye:.4f}, 0>
  look_at <{1000 * math.sin(a):.6f}, {eye:.4f}, {1000 * math.cos(a):.6f}>
  right x*{aspect:.9f}
  up y
  angle {hfov:.9f}
}}
height_field {{
  png "{inputs['heights']}" smooth
  pigment {{
    image_map {{ png "{inputs['shade']}" interpolate 2 }}
    scale <{cols / (cols - 1):.12f}, {rows / (rows - 1):.12f}, 1>
    translate <{-0.5 / (cols - 1):.12f}, {-0.5 / (rows - 1):.12f}, 0>
    rotate x*90
  }}
  finish {{ ambient 1 diffuse 0 }}
  scale <{(cols - 1) * cell:.4f}, {inputs['high'] - inputs['low']:.4f}, {(rows - 1) * cell:.4f}>
  translate <{west:.4f}, {inputs['low']:.4f}, {south:.4f}>
  clipped_by {{ cylinder {{ <0, -20000, 0>, <0, 20000, 0>, {reach:.3f} }} }}
}}
"""


def run_povray(scene_text: str, folder: str, width: int, height: int, tag: str) -> tuple:
    """Render a scene with POV-Ray on all cores; returns (png path, wall seconds, POV-Ray's trace seconds)."""
    pov = os.path.join(folder, f"pov_{tag}.pov")
    png = os.path.join(folder, f"pov_{tag}.png")
    with open(pov, "w") as handle:
        handle.write(scene_text)
    started = time.perf_counter()
    done = _run(["povray", f"+I{pov}", f"+O{png}", f"+W{width}", f"+H{height}", "-D", "-V", "-A", "+FN",
                 f"+WT{os.cpu_count() or 1}"], cwd=folder)
    wall = time.perf_counter() - started
    if done.returncode != 0 or not os.path.exists(png):
        raise RuntimeError(f"POV-Ray failed ({done.returncode}): {done.stderr[-500:]}")
    trace = float("nan")
    for line in done.stderr.splitlines():
        if "Trace Time" in line and "(" in line:
            trace = float(line.split("(")[1].split()[0])
    return png, wall, trace


def first_ground_rows(png: str, background=BACKGROUND) -> np.ndarray:
    """Per column, the first row that is not the background colour (the image height when none is)."""
    image = gdal.Open(png).ReadAsArray()[:3].astype(np.int16)
    ground = np.any(np.abs(image - np.array(background, dtype=np.int16)[:, None, None]) > 1, axis=0)
    return np.where(ground.any(axis=0), ground.argmax(axis=0), image.shape[1])


def discrete_skyline(result) -> np.ndarray:
    """Per column, the first ground row of a render (the image height when the column is all sky)."""
    ground = result.classes > 0
    return np.where(ground.any(axis=0), ground.argmax(axis=0), result.camera.image_height)


def compare_rows(peer_rows, our_rows, height: int) -> dict:
    """RMS, max and mean of (peer - ours) first ground rows, over columns where either shows ground."""
    both = (np.asarray(peer_rows) < height) | (np.asarray(our_rows) < height)
    diff = (np.asarray(peer_rows) - np.asarray(our_rows))[both].astype(np.float64)
    return dict(columns=int(both.sum()), rms_px=float(np.sqrt(np.mean(diff ** 2))),
                max_px=float(np.abs(diff).max()), mean_px=float(diff.mean()),
                within_1px=float(np.mean(np.abs(diff) <= 1.0)))


def try_nviz(setup_: dict, folder: str, eye: float, bearing_deg: float, width: int, height: int) -> dict:
    """Run m.nviz.image under xvfb-run; report its exit, time and whether the image holds a render.

    A render of this view shows the requested background colour over the sky;
    an image without it (or nearly all black) is reported as not a render.
    """
    g, cell = setup_["geotransform"], setup_["cell"]
    rows, cols = setup_["heights"].shape
    ox, oy = setup_["observer"]
    west, south = g[0], g[3] - rows * cell
    span_x, span_y = cols * cell, rows * cell
    a = math.radians(bearing_deg)
    focus = (ox - west + 5000.0 * math.sin(a), oy - south + 5000.0 * math.cos(a), eye - 100.0)
    out = os.path.join(folder, "nviz")
    command = (f"m.nviz.image elevation_map=dem color_map=dem output={out} format=ppm size={width},{height} "
               f"position={(ox - west) / span_x:.6f},{(oy - south) / span_y:.6f} height={eye:.2f} "
               f"perspective={round(2 * math.degrees(math.atan(12.0 / 34.0)))} "
               f"focus={focus[0]:.1f},{focus[1]:.1f},{focus[2]:.1f} bgcolor=213:229:244 "
               f"resolution_fine=1 --quiet")
    lines = [f"r.in.gdal -o input={setup_['dem']} output=dem --quiet --overwrite", "g.region raster=dem"]
    lines += _timed_lines("nviz", command)
    script = _grass_script(folder, lines)
    started = time.perf_counter()
    done = _run(["xvfb-run", "-a", "-s", "-screen 0 1280x1024x24", "grass", "--tmp-location", scenes.UTM_35N,
                 "--exec", script])
    wall = time.perf_counter() - started
    report = dict(returncode=done.returncode, wall_s=wall, valid=False, black_fraction=float("nan"),
                  background_fraction=float("nan"))
    report.update({f"{tag}_s": value for tag, value in _times(done.stdout).items()})
    image_path = out + ".ppm"
    if os.path.exists(image_path):
        image = gdal.Open(image_path).ReadAsArray()[:3]
        report["black_fraction"] = float(np.mean(image.max(axis=0) == 0))
        report["background_fraction"] = float(np.mean(np.all(
            np.abs(image.astype(np.int16) - np.array(BACKGROUND, dtype=np.int16)[:, None, None]) <= 2, axis=0)))
        report["valid"] = report["background_fraction"] > 0.05 and report["black_fraction"] < 0.5
    report["stderr_tail"] = done.stderr.strip().splitlines()[-1:] if done.stderr.strip() else []
    return report


def compare_horizon(s: dict, folder: str, repeats: int, horizon_width: int = 1200,
                    steps=(("fine_d1.0", HORIZON_STEP, 1.0), ("fine_d0.5", HORIZON_STEP, 0.5))) -> dict:
    """r.horizon (point mode, ``-d -c``) against our skyline on the setup view, and numpy emulations.

    Each of `steps` is (tag, azimuth step in degrees, distance coefficient); a run at one azimuth
    per column ('per_column') is added for its time. Ours renders with curvature and refraction 0
    (r.horizon has no refraction) at `horizon_width` px; differences are peer minus ours, over the
    columns whose skyline lies inside the image.
    """
    import perspective_relief as pr
    from perspective_relief import api

    x, y = s["observer"]
    base = dict(dem=s["dem"], observer=(x, y), azimuth=s["azimuth"], max_distance=s["max_distance"])
    bearing = grid_azimuth(s["azimuth"], x, y)
    steps = list(steps)
    probe = pr.render(**base, image_width=horizon_width, outputs=("classes",))
    per_column = probe.camera.horizontal_fov / horizon_width
    steps.append(("per_column", round(per_column, 6), 1.0))
    horizons = run_horizon(s, folder, steps)
    kwargs = dict(base, image_width=horizon_width, refraction=0.0)
    ours_ref = pr.render(**kwargs, sampling=api.REFERENCE_SAMPLING)
    ours_default = timed_render(kwargs, repeats)
    eye = float(ours_ref.metadata["OBSERVER_GROUND_HEIGHT"]) + 1.5
    radius = float(ours_ref.metadata["EARTH_RADIUS"])
    columns = (ours_ref.camera.column_azimuths() - s["azimuth"] + bearing) % 360.0
    emulated_nearest = emulated_horizon(s, columns, eye, 1.0, True, GRASS_EARTH_RADIUS)
    emulated_bilinear = emulated_horizon(s, columns, eye, 0.05, False, radius)
    horizon = dict(width=horizon_width, per_column_step=per_column, earth_radius_ours=radius,
                   default_core_s=ours_default.core, default_e2e_s=ours_default.end_to_end, runs={})
    for tag, (azimuths, elevations, seconds) in horizons.items():
        entry = dict(seconds=seconds, directions=len(azimuths),
                     ratio_core=seconds / ours_default.core, ratio_e2e=seconds / ours_default.end_to_end)
        if tag != "per_column":
            entry["vs_reference"] = compare_columns(ours_ref, peer_at_columns(ours_ref, azimuths, elevations))
            entry["vs_default"] = compare_columns(ours_default.result,
                                                  peer_at_columns(ours_default.result, azimuths, elevations))
        horizon["runs"][tag] = entry
    grass = peer_at_columns(ours_ref, *horizons[steps[0][0]][:2])
    horizon["emulated_nearest_vs"] = steps[0][0]
    horizon["emulated_nearest_vs_grass"] = compare_columns(ours_ref, emulated_nearest, grass)
    horizon["emulated_nearest_vs_ours"] = compare_columns(ours_ref, emulated_nearest)
    horizon["emulated_bilinear_vs_ours"] = compare_columns(ours_ref, emulated_bilinear)
    return horizon


def run_peers(folder: str, repeats: int, pov_sizes=((1200, 800), (4000, 2667)), horizon_width: int = 1200) -> dict:
    """Run every installed peer on the setup view; returns a dict of numbers and notes for the report."""
    import perspective_relief as pr
    from perspective_relief import api

    have = available()
    s = setup(folder)
    report = dict(scene=s["name"], observer=s["observer"], azimuth=s["azimuth"], max_distance=s["max_distance"],
                  available=have, notes=[])
    x, y = s["observer"]
    base = dict(dem=s["dem"], observer=(x, y), azimuth=s["azimuth"], max_distance=s["max_distance"])
    bearing = grid_azimuth(s["azimuth"], x, y)
    report["grid_bearing"] = bearing

    if have["grass"]:
        report["horizon"] = compare_horizon(s, folder, repeats, horizon_width)
    else:
        report["notes"].append("GRASS is not installed: r.horizon and m.nviz.image skipped")

    if have["povray"]:
        light = (s["azimuth"] - 45.0) % 360.0
        inputs = povray_inputs(s, folder, light)
        pov = {}
        for width, _ in pov_sizes:
            kwargs = dict(base, image_width=width, curvature=False)
            reference = pr.render(**kwargs, sampling=api.REFERENCE_SAMPLING)
            default = timed_render(kwargs, repeats)
            camera = reference.camera
            eye = float(reference.metadata["OBSERVER_GROUND_HEIGHT"]) + 1.5
            text = povray_scene(s, inputs, eye, bearing, camera.horizontal_fov, width / camera.image_height)
            walls, traces = [], []
            for _ in range(max(1, min(repeats, 3))):
                png, wall, trace = run_povray(text, folder, width, camera.image_height, f"{width}")
                walls.append(wall)
                traces.append(trace)
            rows = first_ground_rows(png)
            pov[f"{width}x{camera.image_height}"] = dict(
                wall_s=statistics.median(walls), trace_s=statistics.median(traces), runs=len(walls),
                vs_reference=compare_rows(rows, discrete_skyline(reference), camera.image_height),
                vs_default=compare_rows(rows, discrete_skyline(default.result), camera.image_height),
                default_core_s=default.core, default_e2e_s=default.end_to_end,
                ratio_core=statistics.median(walls) / default.core,
                ratio_e2e=statistics.median(walls) / default.end_to_end, png=png)
        report["povray"] = pov
    else:
        report["notes"].append("POV-Ray is not installed: skipped")

    if have["grass"] and have["xvfb-run"]:
        probe = pr.render(**base, image_width=1200, outputs=("classes",))
        eye = float(probe.metadata["OBSERVER_GROUND_HEIGHT"]) + 1.5
        report["nviz"] = try_nviz(s, folder, eye, bearing, 1200, 800)
    else:
        report["notes"].append("xvfb-run or GRASS missing: m.nviz.image skipped")
    return report


def main(argv=None) -> int:
    """Print r.horizon's horizon against ours on one view (the figures bench/README.md quotes)."""
    import argparse
    import tempfile

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--observer", help="LON,LAT of the observer on the Lefka Ori DEM (default its summit)")
    parser.add_argument("--azimuth", type=float, help="true azimuth of the view (default 270, due west)")
    parser.add_argument("--step", type=float, action="append", help="r.horizon azimuth step, degrees "
                        "(repeatable; default 0.01)")
    parser.add_argument("--distance", type=float, action="append", help="r.horizon distance coefficient "
                        "(repeatable; default 1.0)")
    parser.add_argument("--width", type=int, default=1200, help="our image width, px (default 1200)")
    args = parser.parse_args(argv)
    if not available()["grass"]:
        print("GRASS is not installed (apt-get install grass-core)")
        return 1
    observer = tuple(float(v) for v in args.observer.split(",")) if args.observer else None
    steps = [(f"step{step:g}_d{distance:g}", step, distance)
             for step in (args.step or [HORIZON_STEP]) for distance in (args.distance or [1.0])]
    with tempfile.TemporaryDirectory(prefix="perspective-horizon-") as folder:
        s = setup(folder, observer, args.azimuth)
        horizon = compare_horizon(s, folder, 1, args.width, steps)
    print(f"view: {s['name']}, observer {s['observer'][0]:.1f}, {s['observer'][1]:.1f} (a cell centre, raised "
          f"1.5 m for r.horizon), true azimuth {s['azimuth']:g}, {s['max_distance'] / 1000:g} km; ours "
          f"{args.width} px wide, 34 mm on 36 mm, curvature on, refraction 0, reference sampling")
    print("r.horizon -d -c (peer minus ours, degrees, over the columns whose skyline is in the image):")
    for tag, run in horizon["runs"].items():
        versus = run.get("vs_reference")
        if versus:
            print(f"  {tag:>16}: {run['directions']} azimuths, {run['seconds']:.2f} s; RMS {versus['rms_deg']:.3f}, "
                  f"max {versus['max_deg']:.3f}, mean {versus['mean_deg']:+.3f} over {versus['columns']} columns")
    for label, key in (("numpy march, bilinear, 0.05-cell steps, vs ours", "emulated_bilinear_vs_ours"),
                       ("numpy march, nearest cell, 1-cell steps, vs ours", "emulated_nearest_vs_ours"),
                       (f"numpy march, nearest cell, 1-cell steps, vs r.horizon {horizon['emulated_nearest_vs']}",
                        "emulated_nearest_vs_grass")):
        e = horizon[key]
        print(f"  {label}: RMS {e['rms_deg']:.4f}, max {e['max_deg']:.4f}, mean {e['mean_deg']:+.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
