"""ASC, BLF and TRC written by python-can's writers go through the same day build as candump -L."""

from __future__ import annotations

from datetime import UTC, date, datetime
from pathlib import Path

import can
import polars as pl
import pytest
from can.io.trc import TRCFileVersion

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config

from .daycompare import assert_same_telemetry, build_day
from .leafgen import candump_lines, frames_of, make_drive, write_text

DAY = date(2013, 3, 5)
T0 = datetime(2013, 3, 5, 8, 0, tzinfo=UTC).timestamp()


def write_bus_log(writer: can.io.generic.MessageWriter, lines: list[str]) -> None:
    """Feed the frames of candump lines to a python-can writer and close it."""
    for ts, cid, data in frames_of(lines):
        writer.on_message_received(
            can.Message(timestamp=ts, arbitration_id=cid, data=data, is_extended_id=False)
        )
    writer.stop()


@pytest.mark.parametrize(
    ("fmt", "writer"), [("blf", can.BLFWriter), ("asc", can.ASCWriter), ("trc", can.TRCWriter)]
)
def test_bus_log_formats_equal_candump(tmp_path: Path, fmt: str, writer: type) -> None:
    d = make_drive(T0, 120)
    lines = candump_lines(d, rate_hz=1)
    ref = write_text(tmp_path / "candump" / "leaf02" / "drive.log", lines).parent
    vd = tmp_path / fmt / "leaf02"
    vd.mkdir(parents=True)
    write_bus_log(writer(str(vd / f"drive.{fmt}")), lines)
    got = build_day(vd, DAY)
    assert got.height == 120
    assert got["step_energy_kwh"].sum() == pytest.approx(d.energy_kwh(), rel=0.005)
    assert_same_telemetry(got, build_day(ref, DAY), fmt)


def test_trc_without_start_time_is_refused(tmp_path: Path) -> None:
    """TRC 1.0 has only offsets from the file start and no ``;$STARTTIME``: no absolute clock."""
    vd = tmp_path / "leaf02"
    vd.mkdir()
    w = can.TRCWriter(str(vd / "drive.trc"))
    w.file_version = TRCFileVersion.V1_0
    write_bus_log(w, candump_lines(make_drive(T0, 10), rate_hz=1))
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == []
    r = build_telemetry_day(vd, cfg, DAY)
    assert pl.from_arrow(r.table).height == 0
    assert [(i.file, i.severity) for i in r.issues] == [("drive.trc", "error")]
    assert "timestamps are relative and the header has no start date" in r.issues[0].message
