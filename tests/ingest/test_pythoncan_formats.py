"""BLF and TRC written by python-can's writers go through the same day build as candump."""

from __future__ import annotations

from datetime import UTC, date, datetime
from pathlib import Path

import can
import polars as pl
import pytest

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config

from .leafgen import candump_lines, make_drive

T0 = datetime(2013, 3, 5, 8, 0, tzinfo=UTC).timestamp()


@pytest.mark.parametrize(("fmt", "writer"), [("blf", can.BLFWriter), ("asc", can.ASCWriter)])
def test_bus_log_formats(tmp_path: Path, fmt: str, writer: type) -> None:
    d = make_drive(T0, 120)
    vd = tmp_path / "leaf02"
    vd.mkdir()
    w = writer(str(vd / f"drive.{fmt}"))
    for line in candump_lines(d, rate_hz=1):
        ts, _, frame = line.split(" ")
        cid, data = frame.split("#")
        w.on_message_received(
            can.Message(
                timestamp=float(ts[1:-1]),
                arbitration_id=int(cid, 16),
                data=bytes.fromhex(data),
                is_extended_id=False,
            )
        )
    w.stop()
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == [date(2013, 3, 5)]
    r = build_telemetry_day(vd, cfg, date(2013, 3, 5))
    df = pl.from_arrow(r.table)
    assert df["source"].unique().to_list() == [fmt]
    assert df.height == 120
    assert df["step_energy_kwh"].sum() == pytest.approx(d.energy_kwh(), rel=0.005)
