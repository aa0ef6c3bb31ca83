"""``simulate(..., dem=PATH)``: a GeoTIFF of the simulated terrain, readable by the pipeline's DEM source."""

from __future__ import annotations

from datetime import date
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipelines.dem import read_dem
from pipelines.simulate import FaultConfig, simulate
from pipelines.simulate.dem import PIXEL_DEG
from pipelines.simulate.routes import elevation_m


def test_the_dem_covers_the_routes_with_a_public_dems_error(tmp_path: Path) -> None:
    kw = {"start": date(2013, 6, 3), "end": date(2013, 6, 3), "seed": 4, "progress": False}
    simulate(tmp_path / "land", tmp_path / "truth", faults=FaultConfig.none(), dem=tmp_path / "dem.tif", **kw)
    dem = read_dem(tmp_path / "dem.tif")
    assert dem.geographic and dem.transform[0] == pytest.approx(PIXEL_DEG)
    home = pl.read_parquet(tmp_path / "truth" / "vehicles.parquet").row(0, named=True)
    # Around home (where every route starts), heights within a few metres of the true terrain.
    rng = np.random.default_rng(0)
    lat = home["home_lat"] + rng.uniform(-0.01, 0.01, 400)
    lon = home["home_lon"] + rng.uniform(-0.01, 0.01, 400)
    err = dem.sample(lat, lon) - elevation_m(lat, lon)
    assert np.isfinite(err).all()
    assert 0.5 < float(np.sqrt(np.mean(err**2))) < 10.0
    assert not (tmp_path / "dem.tif.tmp").exists()  # written atomically


def test_a_dem_inside_the_landing_zone_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="must not be inside the landing zone"):
        simulate(
            tmp_path / "land",
            tmp_path / "truth",
            start=date(2013, 1, 1),
            end=date(2013, 1, 1),
            progress=False,
            dem=tmp_path / "land" / "dem.tif",
        )
