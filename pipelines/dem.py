"""A user-supplied digital elevation model (GeoTIFF) as an altitude source for trip ends.

``EV_ENERGY_DEM`` (``pipelines.settings.dem_path``) names one GeoTIFF of terrain height in metres,
any coordinate reference system GDAL knows (SRTM/Copernicus 1" tiles in EPSG:4326, a national
DEM in its projected CRS). Read with rasterio (GDAL): georeferencing and CRS handling are its job,
not ours. The trip builder samples it at every trip's start and end position (``trips.start_lat``
..., the means of the first and last seconds with a fix) and ``sql/trip_dem.sql`` puts the
difference in ``net_elevation_m`` with ``elevation_source = 'dem'`` where it is the best source the
trip has (docs/models.md, "Altitude sources": barometric first, then a parking place of many
visits, then the DEM, then a place of few visits, then the track).

Heights are interpolated bilinearly between pixel centres: at 30 m a car park lies between pixels,
and nearest-pixel sampling adds up to half a pixel's slope. A position outside the raster, or next
to a nodata pixel, gets NaN (then another source is used), never a guess.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import duckdb
import numpy as np


class DemError(ValueError):
    """A DEM that is missing or cannot be used; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Dem:
    """One band of terrain heights (NaN = nodata) with its georeferencing."""

    path: Path
    heights: np.ndarray = field(repr=False)  # rows × cols, float64, metres
    # Affine pixel → CRS coordinates (a, b, c, d, e, f) as rasterio gives it: x = a·col + b·row + c.
    transform: tuple[float, float, float, float, float, float]
    crs_wkt: str
    geographic: bool  # the CRS is longitude/latitude in degrees (EPSG:4326 and the like)

    def sample(self, lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
        """Bilinear height at WGS84 positions, m; NaN outside the raster, at nodata or a NaN input."""
        lat = np.asarray(lat, dtype=float)
        lon = np.asarray(lon, dtype=float)
        out = np.full(lat.shape, np.nan)
        ok = np.isfinite(lat) & np.isfinite(lon)
        if not ok.any():
            return out
        x, y = lon[ok], lat[ok]
        if not self.geographic:
            from rasterio.warp import transform as warp  # why: see read_dem

            xs, ys = warp("EPSG:4326", self.crs_wkt, x.tolist(), y.tolist())
            x, y = np.asarray(xs, float), np.asarray(ys, float)
        a, b, c, d, e, f = self.transform
        det = a * e - b * d
        # Inverse affine to fractional pixel indices, then to offsets from pixel centres.
        col = (e * (x - c) - b * (y - f)) / det - 0.5
        row = (-d * (x - c) + a * (y - f)) / det - 0.5
        n_rows, n_cols = self.heights.shape
        c0, r0 = np.floor(col).astype(np.int64), np.floor(row).astype(np.int64)
        inside = (c0 >= 0) & (r0 >= 0) & (c0 + 1 < n_cols) & (r0 + 1 < n_rows)
        values = np.full(x.shape, np.nan)
        if inside.any():
            c0i, r0i = c0[inside], r0[inside]
            fc, fr = col[inside] - c0i, row[inside] - r0i
            h = self.heights
            values[inside] = (
                h[r0i, c0i] * (1 - fc) * (1 - fr)
                + h[r0i, c0i + 1] * fc * (1 - fr)
                + h[r0i + 1, c0i] * (1 - fc) * fr
                + h[r0i + 1, c0i + 1] * fc * fr
            )  # a NaN (nodata) neighbour makes the value NaN: no height from half a cell
        out[ok] = values
        return out


def read_dem(path: str | os.PathLike[str]) -> Dem:
    """Read band 1 of the GeoTIFF at ``path``; :class:`DemError` naming it if it cannot be used."""
    # rasterio (GDAL) is imported here: only a run with a DEM configured pays for loading GDAL.
    import rasterio
    from rasterio.errors import RasterioError

    p = Path(path)
    if not p.is_file():
        raise DemError(f"DEM {p}: no such file (EV_ENERGY_DEM names a GeoTIFF of terrain heights)")
    try:
        with rasterio.open(p) as src:
            if src.count < 1:
                raise DemError(f"DEM {p}: the raster has no band")
            if src.crs is None:
                raise DemError(f"DEM {p}: no coordinate reference system (not a georeferenced GeoTIFF)")
            band = src.read(1, masked=True)
            heights = np.ma.filled(band.astype(float), np.nan)
            t = src.transform
            transform = (t.a, t.b, t.c, t.d, t.e, t.f)
            crs_wkt, geographic = src.crs.to_wkt(), bool(src.crs.is_geographic)
    except RasterioError as exc:
        raise DemError(f"DEM {p}: not a raster GDAL can read ({exc})") from exc
    if abs(transform[0] * transform[4] - transform[1] * transform[3]) == 0:
        raise DemError(f"DEM {p}: degenerate geotransform {transform}")
    if not np.isfinite(heights).any():
        raise DemError(f"DEM {p}: every pixel is nodata")
    return Dem(path=p, heights=heights, transform=transform, crs_wkt=crs_wkt, geographic=geographic)


@lru_cache(maxsize=2)
def _cached(path: str, mtime_ns: int, size: int) -> Dem:
    return read_dem(path)


def load_dem(path: str | os.PathLike[str]) -> Dem:
    """:func:`read_dem`, read once per file version (every vehicle's trips build samples the same DEM)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return read_dem(p)  # raises the DemError that names the file
    return _cached(str(p), st.st_mtime_ns, st.st_size)


def stage_dem_ends(con: duckdb.DuckDBPyConnection, vehicle_id: str, path: Path | None) -> int:
    """Create temp table ``trip_dem_ends`` (trip_id, start_dem_m, end_dem_m) for ``sql/trip_places.sql``.

    The DEM at ``path`` (``settings.dem_path()``) sampled at each of the vehicle's trip ends; no
    rows when ``path`` is None. Returns the number of trips with a height at both ends.
    """
    con.execute(
        "CREATE OR REPLACE TEMP TABLE trip_dem_ends (trip_id VARCHAR, start_dem_m DOUBLE, end_dem_m DOUBLE)"
    )
    if path is None:
        return 0
    dem = load_dem(path)
    ends = con.execute(
        "SELECT trip_id, start_lat, start_lon, end_lat, end_lon FROM trips WHERE vehicle_id = ?",
        [vehicle_id],
    ).fetchnumpy()
    if len(ends["trip_id"]) == 0:
        return 0
    start = dem.sample(_floats(ends["start_lat"]), _floats(ends["start_lon"]))
    end = dem.sample(_floats(ends["end_lat"]), _floats(ends["end_lon"]))
    con.executemany(
        "INSERT INTO trip_dem_ends VALUES (?, ?, ?)",
        [
            (str(t), float(s), float(e))
            for t, s, e in zip(ends["trip_id"], start, end, strict=True)
            if np.isfinite(s) and np.isfinite(e)
        ],
    )
    return int((np.isfinite(start) & np.isfinite(end)).sum())


def _floats(values: np.ndarray) -> np.ndarray:
    """A DuckDB column as float64, NULL (a masked array's mask) as NaN."""
    return np.ma.filled(np.ma.asarray(values, dtype=float), np.nan)
