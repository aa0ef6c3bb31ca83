"""A user-supplied DEM GeoTIFF as the trips' altitude source (pipelines/dem.py, EV_ENERGY_DEM).

Small synthetic GeoTIFFs whose heights are a known plane (bilinear interpolation is exact on a
plane), in geographic and in projected coordinates; the commuting car of test_extended_inputs (two
places, six visits each: too few for the places to beat a DEM) gets the DEM's net elevation; a
missing or unreadable DEM is refused with its file named; the simulator's DEM has the error it
claims.
"""

from __future__ import annotations

from datetime import date, timedelta
from pathlib import Path

import duckdb
import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin

from pipelines.dem import DemError, read_dem
from pipelines.simulate.dem import CORRELATED_SD_M, PIXEL_DEG, dem_grid
from pipelines.simulate.routes import elevation_m
from pipelines.warehouse import Warehouse, build_trips_range
from pipelines.warehouse.runner import install_macros

from .test_extended_inputs import PLACES, TZ, VEHICLE, _scenario

# Heights of the geographic test DEM: z = Z0 + A·(lat − LAT0) + B·(lon − LON0), m.
Z0, A, B, LAT0, LON0 = 40.0, 600.0, 0.0, 50.80, 4.30


def _plane_dem(path: Path, a: float = A, b: float = B) -> Path:
    """A float32 GeoTIFF in EPSG:4326, 1" pixels, over both places of the scenario."""
    north, west = 50.90, 4.25
    rows, cols = int(0.15 / PIXEL_DEG), int(0.20 / PIXEL_DEG)
    lat = north - (np.arange(rows) + 0.5) * PIXEL_DEG
    lon = west + (np.arange(cols) + 0.5) * PIXEL_DEG
    z = Z0 + a * (lat[:, None] - LAT0) + b * (lon[None, :] - LON0)
    profile = dict(driver="GTiff", height=rows, width=cols, count=1, dtype="float32", crs="EPSG:4326")
    with rasterio.open(path, "w", transform=from_origin(west, north, PIXEL_DEG, PIXEL_DEG), **profile) as d:
        d.write(z.astype("float32"), 1)
    return path


def test_heights_are_recovered_in_geographic_and_projected_coordinates(tmp_path: Path):
    dem = read_dem(_plane_dem(tmp_path / "geo.tif", a=600.0, b=-250.0))
    lat = np.array([50.80, 50.8123, 50.85, 50.95, np.nan])
    lon = np.array([4.30, 4.3377, 4.40, 4.30, 4.30])
    want = Z0 + 600.0 * (lat - LAT0) - 250.0 * (lon - LON0)
    got = dem.sample(lat, lon)
    assert got[:3] == pytest.approx(want[:3], abs=1e-3)  # float32 storage
    assert np.isnan(got[3]) and np.isnan(got[4])  # outside the raster; no position
    # UTM 31N (a national DEM's kind of CRS): z = 10 + 0.01·(x − 600 000) m, 25 m pixels.
    path = tmp_path / "utm.tif"
    x0, y0, px = 590_000.0, 5_640_000.0, 25.0
    x = x0 + (np.arange(1200) + 0.5) * px
    z = 10.0 + 0.01 * (x - 600_000.0)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        height=800,
        width=1200,
        count=1,
        dtype="float64",
        crs="EPSG:32631",
        transform=from_origin(x0, y0, px, px),
    ) as d:
        d.write(np.tile(z, (800, 1)), 1)
    from rasterio.warp import transform as warp

    lon_p, lat_p = warp("EPSG:32631", "EPSG:4326", [600_000.0, 605_000.0], [5_630_000.0, 5_625_000.0])
    assert read_dem(path).sample(np.array(lat_p), np.array(lon_p)) == pytest.approx([10.0, 60.0], abs=1e-6)


def test_a_missing_or_unreadable_dem_names_the_file(tmp_path: Path):
    with pytest.raises(DemError, match=r"nowhere\.tif: no such file"):
        read_dem(tmp_path / "nowhere.tif")
    junk = tmp_path / "junk.tif"
    junk.write_bytes(b"this is not a GeoTIFF\n" * 10)
    with pytest.raises(DemError, match=r"junk\.tif: not a raster GDAL can read"):
        read_dem(junk)
    bare = tmp_path / "bare.tif"
    with rasterio.open(bare, "w", driver="GTiff", height=4, width=4, count=1, dtype="float32") as d:
        d.write(np.zeros((4, 4), "float32"), 1)
    with pytest.raises(DemError, match=r"bare\.tif: no coordinate reference system"):
        read_dem(bare)


def test_the_trips_take_the_dem_net_elevation(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Six visits per place (fewer than the 20 from which places beat a DEM): every trip's net
    elevation is the DEM's end minus start height, elevation_source 'dem' (this DEM puts work 3 m
    too high: ±33 m where the truth is ±30 m); without the DEM the same trips use the places
    (±30 m: each trip's GPS error is the same at both ends and every trip visits both places);
    a broken DEM stops the build with the file named."""
    _scenario(tmp_path / "lake")
    days = [date(2013, 6, 3) + timedelta(days=i) for i in range(3)]
    wh = Warehouse(tmp_path)
    monkeypatch.setenv("EV_ENERGY_DEM", str(_plane_dem(tmp_path / "dem.tif", a=A * 33 / 30)))
    with wh.connect() as con:
        build_trips_range(con, tmp_path / "lake", VEHICLE, days, TZ)
        with_dem = con.execute(
            "SELECT elevation_source, net_elevation_m FROM trips ORDER BY start_ts"
        ).fetchall()
        monkeypatch.delenv("EV_ENERGY_DEM")
        build_trips_range(con, tmp_path / "lake", VEHICLE, days, TZ)
        without = con.execute(
            "SELECT elevation_source, net_elevation_m FROM trips ORDER BY start_ts"
        ).fetchall()
        monkeypatch.setenv("EV_ENERGY_DEM", str(tmp_path / "gone.tif"))
        with pytest.raises(DemError, match=r"gone\.tif"):
            build_trips_range(con, tmp_path / "lake", VEHICLE, days, TZ)
    rise = PLACES["work"][2] - PLACES["home"][2]
    assert [s for s, _ in with_dem] == ["dem"] * 6
    assert [n for _, n in with_dem] == pytest.approx([33.0, -33.0] * 3, abs=0.01)
    assert [s for s, _ in without] == ["places"] * 6
    assert [n for _, n in without] == pytest.approx([rise, -rise] * 3, abs=1e-6)


def test_a_place_of_many_visits_beats_the_dem_and_baro_beats_both():
    con = duckdb.connect()
    install_macros(con)
    q = "SELECT net_elevation(?, ?, 100, 110, ?, 200, 205, 50, 20), elevation_source(?, ?, 100, 110, ?, 200, 205)"
    assert con.execute(q, [None, None, 20, None, None, 20]).fetchone() == (10, "places")
    assert con.execute(q, [None, None, 19, None, None, 19]).fetchone() == (5, "dem")
    assert con.execute(q, [1.0, 4.0, 500, 1.0, 4.0, 500]).fetchone() == (3, "baro")
    track = "SELECT net_elevation(NULL, NULL, NULL, NULL, NULL, 200, NULL, 50, 20)"
    assert con.execute(track).fetchone() == (30,)


def test_the_simulators_dem_has_a_public_dems_error():
    """1" pixels of the simulator's terrain: the error against the true terrain at the pixel
    centres has the documented correlated sd plus white noise and whole metres (int16)."""
    heights, (north, west) = dem_grid(50.80, 50.83, 4.35, 4.40, seed=3)
    assert heights.dtype == np.int16
    rows, cols = heights.shape
    lat = north - (np.arange(rows) + 0.5) * PIXEL_DEG
    lon = west + (np.arange(cols) + 0.5) * PIXEL_DEG
    truth = elevation_m(np.repeat(lat, cols), np.tile(lon, rows)).reshape(rows, cols)
    err = heights - truth
    sd = float(err.std())
    assert CORRELATED_SD_M * 0.6 < sd < np.hypot(CORRELATED_SD_M, 1.0) * 1.4, sd
    # Correlated: neighbouring pixels' errors nearly the same (a place's error on every visit).
    assert np.corrcoef(err[:, :-1].ravel(), err[:, 1:].ravel())[0, 1] > 0.7
