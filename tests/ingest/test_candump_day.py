"""candump -L + NMEA to telemetry_1hz, with a known truth, and every kind of bad input."""

from __future__ import annotations

import gzip
import json
from datetime import UTC, date, datetime
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipelines.ingest import (
    TELEMETRY_SCHEMA,
    build_telemetry_day,
    discover_days,
    read_vehicle_config,
    write_partition,
)
from pipelines.shards import shard_key, shard_of

from .leafgen import candump_lines, make_drive, nmea_lines, write_text

DAY = date(2013, 3, 5)
T0 = datetime(2013, 3, 5, 8, 0, tzinfo=UTC).timestamp()


@pytest.fixture
def landing(tmp_path: Path) -> Path:
    vd = tmp_path / "landing" / "leaf01"
    vd.mkdir(parents=True)
    return vd


def _build(vd: Path, day: date = DAY):
    cfg = read_vehicle_config(vd)
    return build_telemetry_day(vd, cfg, day, vd.parent.parent / "index.json")


def test_energy_distance_against_truth(landing: Path, tmp_path: Path) -> None:
    d = make_drive(T0, 900, seed=3)
    write_text(landing / "leaf01_2013-03-05.log.gz", candump_lines(d), gz=True)
    write_text(landing / "leaf01_2013-03-05.nmea", nmea_lines(d))
    cfg = read_vehicle_config(landing)
    assert discover_days(landing, cfg, tmp_path / "index.json") == [DAY]
    r = _build(landing)
    assert [i for i in r.issues if i.severity == "error"] == []
    assert r.table.schema.equals(TELEMETRY_SCHEMA, check_metadata=False)
    df = pl.from_arrow(r.table)
    assert df.height == 900 and df["ts"].is_unique().all() and df["ts"].is_sorted()
    e = df["step_energy_kwh"].sum()
    assert e == pytest.approx(d.energy_kwh(), rel=0.005)
    assert df["step_distance_km"].sum() == pytest.approx(d.distance_km(), rel=0.01)
    # power is the mean of per-frame V·I, current + = discharge: positive while driving
    assert (df["battery_power_kw"] > 0).mean() > 0.8
    assert df["speed_source"].unique().to_list() == ["can"]
    # GPS speed from positions agrees with the CAN speed on a clean track
    both = df.filter(pl.col("speed_gps_kmh").is_not_null() & (pl.col("speed_can_kmh") > 10))
    assert (both["speed_gps_kmh"] - both["speed_can_kmh"]).abs().median() < 1.5
    assert df["soc_pct"].null_count() == 0 and df["ambient_c"][0] == 12.5 and df["hvac_on"].all()
    assert not df["is_lapse"].any() and df["gps_fix"].all() and not df["position_jump"].any()
    assert df["n_frames"][5] == 24  # 10 × 0x1DB + 10 × 0x284 + SOC, climate, GIDs, limits
    assert r.report["frames_read"] == 900 * 24


def test_write_partition_atomic_replace_and_metadata(landing: Path, tmp_path: Path) -> None:
    d = make_drive(T0, 120)
    write_text(landing / "a.log", candump_lines(d, rate_hz=1))
    r = _build(landing)
    lake = tmp_path / "lake"
    path = write_partition(lake, "leaf01", DAY, r.table, r.report)
    shard = shard_key(shard_of("leaf01"))
    assert path == lake / "telemetry_1hz" / "date=2013-03-05" / f"shard={shard}" / "part.parquet"
    meta = json.loads(pq.read_schema(path).metadata[b"ev_energy"])
    assert meta["sign_convention"]["battery_current_a"] == "+ = discharge"
    assert meta["source_files"] == {"leaf01": ["a.log"]} and meta["units"]["speed_kmh"] == "km/h"
    assert pq.read_table(path).num_rows == 120
    write_partition(lake, "leaf01", DAY, r.table.slice(0, 10), r.report)  # rerun replaces
    assert pq.read_table(path).num_rows == 10
    assert [p.name for p in path.parent.iterdir()] == ["part.parquet"]  # no temp files left
    write_partition(lake, "leaf01", DAY, r.table.slice(0, 0), r.report)
    assert not path.exists()
    reports = lake / "ingest_reports" / "date=2013-03-05" / f"shard={shard}" / "reports.json"
    assert set(json.loads(reports.read_text())) == {"leaf01"}


def test_no_gps_side_file_uses_can_speed(landing: Path) -> None:
    d = make_drive(T0, 200)
    write_text(landing / "x.log", candump_lines(d, rate_hz=1))
    df = pl.from_arrow(_build(landing).table)
    assert df["lat"].null_count() == df.height and not df["gps_fix"].any()
    assert df["step_distance_km"].sum() == pytest.approx(d.distance_km(), rel=0.01)


def test_midnight_crossing_and_local_days(landing: Path) -> None:
    # 22:55 UTC = 23:55 Brussels: the drive crosses local midnight
    t0 = datetime(2013, 3, 5, 22, 55, tzinfo=UTC).timestamp()
    d = make_drive(t0, 600)
    write_text(landing / "night.log", candump_lines(d, rate_hz=1))
    cfg = read_vehicle_config(landing)
    assert discover_days(landing, cfg) == [date(2013, 3, 5), date(2013, 3, 6)]
    a = pl.from_arrow(_build(landing, date(2013, 3, 5)).table)
    b = pl.from_arrow(_build(landing, date(2013, 3, 6)).table)
    assert a.height == 300 and b.height == 300
    assert b["lapse_s"][0] == 1.0  # the previous second came from the same file
    total = a["step_energy_kwh"].sum() + b["step_energy_kwh"].sum()
    assert total == pytest.approx(d.energy_kwh(), rel=0.005)


def test_bad_input_never_raises(landing: Path) -> None:
    d = make_drive(T0, 300)
    lines = candump_lines(d, rate_hz=1)
    lines[50] = "this is garbage"
    lines[60] = lines[60][:25]  # cut line
    # the clock jumps back by an hour for 20 frames
    for k in range(100, 120):
        ts, rest = lines[k][1:].split(")", 1)
        lines[k] = f"({float(ts) - 3600:.6f}){rest}"
    raw = gzip.compress(("\n".join(lines) + "\n").encode())
    (landing / "trunc.log.gz").write_bytes(raw[: len(raw) * 3 // 4])
    (landing / "screen.log").write_text("  can0  1DB   [8]  AA BB CC DD EE FF 00 11\n" * 20)
    (landing / "notes.bin").write_bytes(bytes(range(256)) * 4)
    before = {p.name: p.read_bytes() for p in landing.iterdir()}
    r = _build(landing)
    msgs = {(i.file, i.severity): i for i in r.issues}
    assert ("screen.log", "error") in msgs and "no timestamps" in msgs["screen.log", "error"].message
    assert ("notes.bin", "error") in msgs
    trunc = [i for i in r.issues if i.file == "trunc.log.gz"]
    text = " ".join(i.message for i in trunc)
    assert "truncated" in text and "clock jumps back" in text and "not candump -L" in text
    garbage = next(i for i in trunc if "not candump -L" in i.message)
    assert garbage.line == 51
    jump = next(i for i in trunc if "clock jumps back" in i.message)
    assert jump.line == 101
    assert r.report["frames_dropped"]["out_of_order"] == 20
    assert r.table.num_rows > 100
    assert before == {p.name: p.read_bytes() for p in landing.iterdir()}  # raw files untouched


def test_wrong_car_asc(landing: Path, can_samples_dir: Path) -> None:
    (landing / "kona.asc").write_bytes(
        (can_samples_dir / "bms_diagnostics_Main_Relay_plus_On.asc").read_bytes()
    )
    cfg = read_vehicle_config(landing)
    days = discover_days(landing, cfg)
    assert days == [date(2023, 11, 9)]
    r = build_telemetry_day(landing, cfg, days[0])
    assert r.table.num_rows == 0
    err = [i for i in r.issues if i.severity == "error"]
    assert err and err[0].file == "kona.asc" and "wrong car" in err[0].message
    assert "0x594" in err[0].message or "0x" in err[0].message


def test_two_files_same_seconds(landing: Path) -> None:
    d = make_drive(T0, 200)
    lines = candump_lines(d, rate_hz=1)
    write_text(landing / "a.log", lines)
    write_text(landing / "b.log", lines[200:])  # a copy of part of the same seconds
    r = _build(landing)
    ov = [i for i in r.issues if "same seconds" in i.message]
    assert ov and ov[0].file == "b.log" and "a.log" in ov[0].message
    df = pl.from_arrow(r.table)
    assert df["step_energy_kwh"].sum() == pytest.approx(d.energy_kwh(), rel=0.005)


def test_bad_crc_frames_dropped_and_counted(landing: Path) -> None:
    d = make_drive(T0, 100)
    lines = candump_lines(d, rate_hz=10)
    bad = [k for k, ln in enumerate(lines) if " 1DB#" in ln][::50]
    for k in bad:
        lines[k] = lines[k][:-2] + ("00" if not lines[k].endswith("00") else "01")
    write_text(landing / "c.log", lines)
    r = _build(landing)
    assert r.report["frames_dropped"]["bad_crc"] == len(bad)
    assert np.isfinite(pl.from_arrow(r.table)["battery_power_kw"].to_numpy()).all()


def test_a_file_whose_clock_is_no_loggers_is_refused_by_name(landing: Path, tmp_path: Path) -> None:
    """Timestamps of the year 33 000 (a bit flip in a binary time base, fuzz: MF4): no day, no crash,
    the file refused with its reason; the good file beside it still gives its day."""
    from pipelines.landing import days_with_data

    write_text(landing / "good.log", candump_lines(make_drive(T0, 120, seed=1)))
    write_text(landing / "wild.log", candump_lines(make_drive(1e12, 120, seed=1)))
    found = days_with_data(landing.parent, tmp_path / "home")
    assert found["leaf01"] == [DAY]
    (refused,) = [r for r in found.refused if r.file == "wild.log"]
    assert "timestamps out of range" in refused.reason
