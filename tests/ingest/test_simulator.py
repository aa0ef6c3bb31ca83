"""End to end on the simulator's landing zone: daily battery energy and distance against its truth."""

from __future__ import annotations

from datetime import date
from pathlib import Path

import polars as pl
import pytest

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config

simulate_mod = pytest.importorskip("pipelines.simulate")


def test_daily_energy_and_distance_vs_truth(tmp_path: Path) -> None:
    from pipelines.simulate.faults import FaultConfig

    simulate_mod.simulate(
        tmp_path / "landing",
        tmp_path / "truth",
        vehicles=1,
        start=date(2013, 3, 4),
        end=date(2013, 3, 7),
        seed=7,
        faults=FaultConfig.none(),
        progress=False,
    )
    vd = next((tmp_path / "landing").iterdir())
    cfg = read_vehicle_config(vd)
    trips = pl.read_parquet(tmp_path / "truth" / "trips.parquet").with_columns(
        pl.col("start_ts").dt.convert_time_zone(cfg.timezone).dt.date().alias("day")
    )
    days = discover_days(vd, cfg, tmp_path / "index.json")
    assert days
    checked = 0
    for d in days:
        r = build_telemetry_day(vd, cfg, d, tmp_path / "index.json")
        assert not [i for i in r.issues if i.severity == "error"]
        df = pl.from_arrow(r.table)
        tr = trips.filter(pl.col("day") == d)
        if tr.height == 0:
            continue
        # the logger also records parked/charging time: compare inside the truth's trip windows
        inside = pl.any_horizontal(
            [
                (pl.col("ts") >= a) & (pl.col("ts") <= b)
                for a, b in zip(tr["start_ts"], tr["end_ts"], strict=True)
            ]
        )
        w = df.filter(inside)
        assert w["step_energy_kwh"].sum() == pytest.approx(tr["energy_kwh"].sum(), rel=0.005), d
        assert w["step_distance_km"].sum() == pytest.approx(tr["distance_km"].sum(), rel=0.01), d
        checked += 1
    assert checked >= 2
