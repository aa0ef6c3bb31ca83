"""TUM i3 trip reader against the real files."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import polars as pl

from pipelines.ingest.formats.tum import parse_overview_date, read_overview, read_tum_trip


def test_read_tum_trip_sign_and_shape(tum_dir: Path) -> None:
    df = read_tum_trip(tum_dir / "TripA01.csv.gz")
    assert df.columns[:5] == ["time_s", "speed_kmh", "elevation_m", "battery_voltage_v", "battery_current_a"]
    assert df.height == 10090  # 10091 lines minus the header
    assert df["time_s"][1] - df["time_s"][0] == 0.1 or abs(df["time_s"][1] - 0.1) < 1e-9
    # Source sign: negative while discharging. Ours: + = discharge, so net trip energy is positive.
    t = df["time_s"].to_numpy()
    p = (df["battery_voltage_v"] * df["battery_current_a"]).to_numpy()
    assert np.trapezoid(p, t) > 0
    # first row of the raw file is -2.2 A at rest (discharging a little): stored +2.2
    assert df["battery_current_a"][0] == 2.2


def test_read_tum_trip_b_header_duplicate_column(tum_dir: Path) -> None:
    df = read_tum_trip(tum_dir / "TripB03.csv.gz")  # 48 columns, "Temperature Vent right" twice
    assert df.height > 10_000
    assert df["ambient_c"][0] == 3.5  # not "Ambient Temperature Sensor" (3.63)


def test_read_tum_trip_plain_csv(tum_dir: Path, tmp_path: Path) -> None:
    plain = tmp_path / "TripA04.csv"
    plain.write_bytes(gzip.decompress((tum_dir / "TripA04.csv.gz").read_bytes()))
    a = read_tum_trip(plain)
    b = read_tum_trip(tum_dir / "TripA04.csv.gz")
    assert a.equals(b)


def test_overview_dates_with_underscore_variant(tum_dir: Path) -> None:
    ov = read_overview(tum_dir / "overview.csv")
    b03 = ov.filter(pl.col("trip") == "TripB03")["start_utc"][0]
    assert str(b03) == "2019-12-08 08:38:26+00:00"  # 09:38:26 CET
    a01 = ov.filter(pl.col("trip") == "TripA01")["start_utc"][0]
    assert str(a01) == "2019-06-25 11:21:14+00:00"  # 13:21:14 CEST
    assert parse_overview_date("2019_12_09_07-58-11").hour == 7
