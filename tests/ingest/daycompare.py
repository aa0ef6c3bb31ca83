"""Test-side helper: one day built from a folder, and the same-telemetry check between two folders."""

from __future__ import annotations

from datetime import date
from pathlib import Path

import polars as pl
from polars.testing import assert_frame_equal

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config


def build_day(vehicle_dir: Path, day: date) -> pl.DataFrame:
    """The day's telemetry of a folder; the day must be the only one discovered and build clean."""
    cfg = read_vehicle_config(vehicle_dir)
    assert discover_days(vehicle_dir, cfg) == [day]
    r = build_telemetry_day(vehicle_dir, cfg, day)
    assert [i for i in r.issues if i.severity == "error"] == [], r.issues
    return pl.from_arrow(r.table)  # type: ignore[return-value]


def assert_same_telemetry(got: pl.DataFrame, ref: pl.DataFrame, fmt: str) -> None:
    """Every column equal to the candump reference, except ``source`` which names the format."""
    assert got.height > 0
    assert got["source"].unique().to_list() == [fmt]
    assert ref["source"].unique().to_list() == ["candump"]
    assert_frame_equal(got.drop("source"), ref.drop("source"))
