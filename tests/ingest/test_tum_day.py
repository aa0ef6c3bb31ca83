"""TUM trips through build_telemetry_day: energy equals the raw 10 Hz V·I integral, distance the sheet."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config
from pipelines.ingest.formats.tum import read_overview, read_tum_trip

TRIPS = ["TripA03", "TripA04", "TripA05", "TripB03"]


@pytest.fixture
def tum_vehicle(tmp_path: Path, tum_dir: Path) -> Path:
    vd = tmp_path / "i3"
    vd.mkdir()
    for t in TRIPS:
        (vd / f"{t}.csv.gz").symlink_to(tum_dir / f"{t}.csv.gz")
    (vd / "overview.csv").symlink_to(tum_dir / "overview.csv")
    (vd / "vehicle.toml").write_text('timezone = "Europe/Berlin"\n')
    return vd


def test_tum_energy_and_distance(tum_vehicle: Path, tum_dir: Path) -> None:
    cfg = read_vehicle_config(tum_vehicle)
    days = discover_days(tum_vehicle, cfg)
    assert [str(d) for d in days] == ["2019-06-28", "2019-12-08"]
    df = pl.concat([pl.from_arrow(build_telemetry_day(tum_vehicle, cfg, d).table) for d in days])
    ov = read_overview(tum_dir / "overview.csv").with_row_index("idx")
    # A03 -> A04 -> A05 follow each other by seconds: three distinct source_trip values, in order
    assert df.filter(pl.col("ts").dt.date() == days[0])["source_trip"].unique(maintain_order=True).len() == 3
    for t in TRIPS:
        row = ov.filter(pl.col("trip") == t)
        g = df.filter(pl.col("source_trip") == row["idx"][0])
        raw = read_tum_trip(tum_dir / f"{t}.csv.gz")
        truth = np.trapezoid(
            (raw["battery_voltage_v"] * raw["battery_current_a"]).to_numpy(), raw["time_s"].to_numpy()
        )
        assert truth > 0  # + = discharge
        assert g["step_energy_kwh"].sum() == pytest.approx(truth / 3.6e6, rel=0.005), t
        assert g["step_distance_km"].sum() == pytest.approx(row["distance_km"][0], rel=0.01), t
    assert df["source"].unique().to_list() == ["tum_i3"]


def test_tum_without_overview_is_refused(tmp_path: Path, tum_dir: Path) -> None:
    vd = tmp_path / "i3b"
    vd.mkdir()
    (vd / "TripA01.csv.gz").symlink_to(tum_dir / "TripA01.csv.gz")
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == []
    from datetime import date

    r = build_telemetry_day(vd, cfg, date(2019, 6, 25))
    assert r.table.num_rows == 0
    assert [(i.file, i.severity) for i in r.issues] == [("TripA01.csv.gz", "error")]
    assert "expected the publisher's overview sheet" in r.issues[0].message
