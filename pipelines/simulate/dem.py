"""A DEM of the simulator's own terrain, with the resolution and error of a public one (SRTM 1").

``ev-energy simulate --dem PATH`` writes it beside the landing zone so the pipeline's DEM altitude
source (``pipelines.dem``, ``EV_ENERGY_DEM``) can be measured against the truth. What makes it like
SRTM/Copernicus GLO-30 rather than the truth:

* 1 arc-second pixels (about 31 m × 20 m at 50.8° N) of the terrain field ``routes.elevation_m``
  at their centres, read back by bilinear interpolation: the hills shorter than a few pixels are
  smoothed away;
* an error field correlated over about 500 m (canopy, buildings and radar speckle do not change
  from one pixel to the next: a parking place's error is the same on every visit), sd
  :data:`CORRELATED_SD_M`, plus white noise per pixel, sd :data:`WHITE_SD_M` (SRTM's absolute
  vertical error over Europe is a few metres RMS);
* whole metres (int16, as the SRTM tiles are stored).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipelines.simulate.routes import elevation_m

PIXEL_DEG = 1.0 / 3600.0  # 1 arc-second
CORRELATED_SD_M = 3.0
CORRELATION_PX = 16  # ~500 m: the coarse grid the correlated error is drawn on
WHITE_SD_M = 1.0
MARGIN_DEG = 0.01  # beyond the outermost route point
NODATA = -32768


def dem_grid(
    lat_min: float, lat_max: float, lon_min: float, lon_max: float, seed: int
) -> tuple[np.ndarray, tuple[float, float]]:
    """Heights (rows north to south, int16 m) of the box and its north-west corner (lat, lon)."""
    rng = np.random.default_rng([seed, 0xD_E_3])
    north, west = lat_max + MARGIN_DEG, lon_min - MARGIN_DEG
    n_rows = int(np.ceil((north - (lat_min - MARGIN_DEG)) / PIXEL_DEG))
    n_cols = int(np.ceil((lon_max + MARGIN_DEG - west) / PIXEL_DEG))
    lat = north - (np.arange(n_rows) + 0.5) * PIXEL_DEG
    lon = west + (np.arange(n_cols) + 0.5) * PIXEL_DEG
    heights = np.empty((n_rows, n_cols))
    for r0 in range(0, n_rows, 512):  # row blocks: the terrain field is a sum of waves per point
        lat_b = lat[r0 : r0 + 512]
        heights[r0 : r0 + lat_b.size] = elevation_m(
            np.repeat(lat_b, n_cols), np.tile(lon, lat_b.size)
        ).reshape(lat_b.size, n_cols)
    # Correlated error: a coarse grid of independent draws, interpolated bilinearly to the pixels,
    # then rescaled to its sd (interpolation shrinks it between the coarse nodes).
    coarse = rng.normal(0.0, 1.0, (n_rows // CORRELATION_PX + 2, n_cols // CORRELATION_PX + 2))
    rr = np.arange(n_rows) / CORRELATION_PX
    cc = np.arange(n_cols) / CORRELATION_PX
    r0i, c0i = rr.astype(int), cc.astype(int)
    fr, fc = (rr - r0i)[:, None], (cc - c0i)[None, :]
    field = (
        coarse[np.ix_(r0i, c0i)] * (1 - fr) * (1 - fc)
        + coarse[np.ix_(r0i, c0i + 1)] * (1 - fr) * fc
        + coarse[np.ix_(r0i + 1, c0i)] * fr * (1 - fc)
        + coarse[np.ix_(r0i + 1, c0i + 1)] * fr * fc
    )
    field *= CORRELATED_SD_M / max(float(field.std()), 1e-9)
    noisy = heights + field + rng.normal(0.0, WHITE_SD_M, heights.shape)
    return np.round(noisy).astype(np.int16), (north, west)


def write_dem(path: Path, lats: np.ndarray, lons: np.ndarray, seed: int) -> Path:
    """Write the DEM covering every position in ``lats``/``lons`` as a GeoTIFF (EPSG:4326), atomically."""
    import rasterio  # why: only a simulation asked for a DEM loads GDAL
    from rasterio.transform import from_origin

    path = Path(path)
    heights, (north, west) = dem_grid(
        float(np.min(lats)), float(np.max(lats)), float(np.min(lons)), float(np.max(lons)), seed
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with rasterio.open(
        tmp,
        "w",
        driver="GTiff",
        height=heights.shape[0],
        width=heights.shape[1],
        count=1,
        dtype="int16",
        crs="EPSG:4326",
        transform=from_origin(west, north, PIXEL_DEG, PIXEL_DEG),
        nodata=NODATA,
        compress="deflate",
    ) as dst:
        dst.write(heights, 1)
    tmp.replace(path)
    return path
