"""The benchmark's scenes: DEMs, observers and view directions, and the DEMs of the cost sweeps.

Scenes:

- ``analytic``: cones, a ridge and a gentle swell on a plane, 30 m cells over a
  40 km square in UTM 35N (EPSG:32635), written to a temporary GeoTIFF.
- ``jacksboro``: matplotlib's SRTM3 sample (EPSG:4326, about 75 x 93 m cells)
  with the observer and target of ``perspective_relief.sample_data``.
- ``lefka_valley`` and ``lefka_summit``: SRTM1 (about 25 x 31 m cells) of the
  Lefka Ori, the method paper's study area, when the shared DEM is present.

The valley observer stands at Vrysses (75 m) in the Apokoronas valley and looks
south-west at Pachnes (2444 m in SRTM), 16.7 km away; the render shows the high
peaks as the skyline, 8 to 17 km off. The Omalos plateau (23.90 E, 35.33 N),
looking toward 24.08 E, 35.29 N, is not a scene: its own rim hides the peaks,
so the skyline there is only 2 to 3 km away. The summit observer
stands on the 2211 m top at 24.1161 E, 35.2981 N and looks due west across the
high range toward Pachnes, out to the paper's 15 km.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np
from osgeo import gdal, osr

gdal.UseExceptions()

WIDTHS = (360, 1200, 4000)
UTM_35N = "EPSG:32635"
LEFKA_ORI_RELATIVE = ("..", "shared", "data", "dem", "crete_lefka_ori_srtm1",
                      "lefka_ori_srtm1_35.15-35.50N_23.75-24.30E.tif")

ANALYTIC_ORIGIN = (500000.0, 3940020.0)  # north-west corner of the analytic DEM, EPSG:32635
ANALYTIC_CELL = 30.0
ANALYTIC_CELLS = 1334                    # 40.02 km square


@dataclass(frozen=True)
class Scene:
    """A DEM and a camera placement; ``render_kwargs(width)`` gives the arguments of ``render``."""

    name: str
    description: str
    dem: str
    observer: tuple
    observer_crs: str | None = None
    target: tuple | None = None
    target_crs: str | None = None
    azimuth: float | None = None
    max_distance: float = 15000.0
    observer_height: float = 1.5
    extra: dict = field(default_factory=dict)

    def render_kwargs(self, width: int) -> dict:
        """Keyword arguments of ``perspective_relief.render`` for an image `width` pixels wide."""
        kwargs = dict(dem=self.dem, observer=self.observer, observer_crs=self.observer_crs,
                      observer_height=self.observer_height, image_width=int(width),
                      max_distance=self.max_distance, **self.extra)
        if self.target is not None:
            kwargs.update(target=self.target, target_crs=self.target_crs)
        else:
            kwargs.update(azimuth=self.azimuth)
        return kwargs


def repo_root() -> str:
    """The repository: the folder holding ``bench/``."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def lefka_ori_path() -> str | None:
    """The shared Lefka Ori SRTM1 GeoTIFF, resolved as ``<repo>/../shared/...``, or None when absent."""
    path = os.path.normpath(os.path.join(repo_root(), *LEFKA_ORI_RELATIVE))
    return path if os.path.isfile(path) else None


def write_geotiff(path: str, heights: np.ndarray, geotransform, crs: str, nodata=None) -> str:
    """Write `heights` as a one-band float32 GeoTIFF (tiled, deflate) and return `path`."""
    srs = osr.SpatialReference()
    srs.SetFromUserInput(crs)
    rows, cols = heights.shape
    dataset = gdal.GetDriverByName("GTiff").Create(path, cols, rows, 1, gdal.GDT_Float32,
                                                   ["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3"])
    dataset.SetGeoTransform(tuple(geotransform))
    dataset.SetProjection(srs.ExportToWkt())
    band = dataset.GetRasterBand(1)
    if nodata is not None:
        band.SetNoDataValue(nodata)
    band.WriteArray(heights.astype(np.float32))
    band.FlushCache()
    dataset = None
    return path


def analytic_heights() -> np.ndarray:
    """Heights of the analytic DEM: a 100 m plane with a 20 m swell, four cones and a ridge."""
    n = ANALYTIC_CELLS
    x0, y0 = ANALYTIC_ORIGIN
    x = x0 + ANALYTIC_CELL * (np.arange(n) + 0.5)
    y = y0 - ANALYTIC_CELL * (np.arange(n) + 0.5)
    gx, gy = np.meshgrid(x, y)
    z = 100.0 + 20.0 * np.sin(2 * math.pi * gx / 2000.0) * np.cos(2 * math.pi * gy / 2600.0)
    cones = [(518000.0, 3909000.0, 600.0, 1500.0), (523500.0, 3913000.0, 1200.0, 3000.0),
             (516000.0, 3917500.0, 1500.0, 3500.0), (521000.0, 3907500.0, 300.0, 800.0)]
    for cx, cy, height, radius in cones:
        z += height * np.clip(1.0 - np.hypot(gx - cx, gy - cy) / radius, 0.0, None)
    # A straight ridge, triangular in section, across the view 11 km north of the observer.
    along = np.clip(1.0 - np.abs(gx - 521000.0) / 7000.0, 0.0, 1.0)
    z += 900.0 * np.clip(1.0 - np.abs(gy - 3916000.0) / 1500.0, 0.0, None) * np.minimum(1.0, 3.0 * along)
    return z


def analytic_dem(folder: str) -> str:
    """Write the analytic DEM into `folder` and return its path."""
    geotransform = (ANALYTIC_ORIGIN[0], ANALYTIC_CELL, 0.0, ANALYTIC_ORIGIN[1], 0.0, -ANALYTIC_CELL)
    return write_geotiff(os.path.join(folder, "analytic_utm35n_30m.tif"), analytic_heights(), geotransform, UTM_35N)


def fractal_heights(cells: int, cell: float, seed: int = 3, hurst: float = 0.8, relief: float = 2000.0) -> np.ndarray:
    """Fractal terrain by spectral synthesis: amplitude ~ k^-(hurst + 1), scaled to 0..`relief` metres."""
    rng = np.random.default_rng(seed)
    kx = np.fft.rfftfreq(cells, d=cell)
    ky = np.fft.fftfreq(cells, d=cell)
    k = np.hypot(*np.meshgrid(kx, ky))
    k[0, 0] = 1.0
    amplitude = k ** -(hurst + 1.0)
    amplitude[0, 0] = 0.0
    spectrum = amplitude * np.exp(2j * math.pi * rng.random(k.shape))
    z = np.fft.irfft2(spectrum, s=(cells, cells))
    z -= z.min()
    return (relief * z / z.max()).astype(np.float32)


def fractal_dem(folder: str, size_m: float = 100000.0, cell: float = 30.0) -> str:
    """Write a fractal DEM `size_m` square with `cell` cells in UTM 35N into `folder`; return its path."""
    cells = int(round(size_m / cell))
    geotransform = (400000.0, cell, 0.0, 3950000.0, 0.0, -cell)
    path = os.path.join(folder, f"fractal_{size_m / 1000:g}km_{cell:g}m.tif")
    return write_geotiff(path, fractal_heights(cells, cell), geotransform, UTM_35N)


def fractal_summit(path: str, radius_m: float = 10000.0) -> tuple:
    """The centre of the highest cell within `radius_m` of a DEM's centre, in its CRS.

    An observer there sees far terrain over the near, so the reach of the view,
    not the first ridge, bounds how far a column is marched.
    """
    dataset = gdal.Open(path)
    g = dataset.GetGeoTransform()
    heights = dataset.GetRasterBand(1).ReadAsArray()
    rows, cols = heights.shape
    i, j = np.mgrid[0:rows, 0:cols]
    near = np.hypot((i + 0.5 - rows / 2) * g[5], (j + 0.5 - cols / 2) * g[1]) <= radius_m
    k = np.argmax(np.where(near, heights, -np.inf))
    row, col = divmod(int(k), cols)
    return g[0] + (col + 0.5) * g[1], g[3] + (row + 0.5) * g[5]


def warp_to_utm(source: str, destination: str, cell: float) -> str:
    """Resample `source` onto a `cell`-metre grid in UTM 35N: mean when coarsening, bilinear otherwise."""
    dataset = gdal.Open(source)
    native = abs(dataset.GetGeoTransform()[1]) * 111320.0 * math.cos(math.radians(35.3))
    method = "average" if cell > 1.5 * native else "bilinear"
    gdal.Warp(destination, source, dstSRS=UTM_35N, xRes=cell, yRes=cell, resampleAlg=method,
              outputType=gdal.GDT_Float32, targetAlignedPixels=True,
              creationOptions=["TILED=YES", "COMPRESS=DEFLATE", "PREDICTOR=3"])
    return destination


def lefka_valley(dem: str) -> Scene:
    """Vrysses in the Apokoronas valley, looking south-west at Pachnes over 20 km."""
    return Scene("lefka_valley", "Lefka Ori SRTM1: Vrysses (75 m) toward Pachnes, 20 km", dem,
                 (24.22, 35.37), "EPSG:4326", target=(24.0319, 35.2919), target_crs="EPSG:4326",
                 max_distance=20000.0)


def lefka_summit(dem: str, observer_crs: str = "EPSG:4326") -> Scene:
    """The 2211 m summit at 24.1161 E, 35.2981 N, looking due west across the range over 15 km."""
    return Scene("lefka_summit", "Lefka Ori SRTM1: 2211 m summit looking west, 15 km", dem,
                 (24.1161, 35.2981), observer_crs, azimuth=270.0, max_distance=15000.0)


def build_scenes(folder: str, names=None) -> list:
    """The benchmark scenes whose data exist, DEMs written into `folder`; only `names` when given."""
    from perspective_relief import sample_data

    scenes = [Scene("analytic", "analytic cones and ridge on a plane, UTM 35N 30 m, 15 km",
                    analytic_dem(folder), (520000.0, 3905000.0), target=(520000.0, 3920000.0))]
    jacksboro = sample_data.jacksboro_geotiff(os.path.join(folder, "jacksboro_srtm3.tif"))
    scenes.append(Scene("jacksboro", "Jacksboro SRTM3 (matplotlib sample), 15 km", jacksboro,
                        sample_data.OBSERVER_LONLAT, "EPSG:4326", target=sample_data.TARGET_LONLAT,
                        target_crs="EPSG:4326"))
    lefka = lefka_ori_path()
    if lefka:
        scenes += [lefka_valley(lefka), lefka_summit(lefka)]
    return [s for s in scenes if names is None or s.name in names]
