"""ASAM MDF4 bus logs written with asammdf go through the same day build as candump -L."""

from __future__ import annotations

from datetime import UTC, date, datetime
from pathlib import Path

import numpy as np
from asammdf import MDF, Signal
from asammdf.blocks import v4_constants as v4c
from asammdf.blocks.source_utils import Source

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config
from pipelines.ingest.formats.mf4 import read_mf4

from .daycompare import assert_same_telemetry, build_day
from .leafgen import candump_lines, frames_of, make_drive, write_text

DAY = date(2013, 3, 5)
START = datetime(2013, 3, 5, 8, 0, tzinfo=UTC)
# Field names of the ASAM bus-logging CAN_DataFrame composition, as asammdf's reader looks them up.
_FIELDS = [
    ("CAN_DataFrame.BusChannel", "u1"),
    ("CAN_DataFrame.ID", "<u4"),
    ("CAN_DataFrame.IDE", "u1"),
    ("CAN_DataFrame.DLC", "u1"),
    ("CAN_DataFrame.DataLength", "u1"),
    ("CAN_DataFrame.DataBytes", "u1", (8,)),
]


def write_mf4(path: Path, buses: dict[str, list[tuple[float, int, bytes]]]) -> Path:
    """An MDF 4.10 bus log: one ``CAN_DataFrame`` channel group per bus, times relative to the header."""
    mdf = MDF(version="4.10")
    mdf.header.start_time = START
    for k, (bus, frames) in enumerate(buses.items(), start=1):
        n = len(frames)
        t = np.array([f[0] for f in frames]) - START.timestamp()
        samples = np.rec.fromarrays(
            [
                np.full(n, k, np.uint8),
                np.array([f[1] for f in frames], np.uint32),
                np.zeros(n, np.uint8),
                np.array([len(f[2]) for f in frames], np.uint8),
                np.array([len(f[2]) for f in frames], np.uint8),
                np.array([list(f[2].ljust(8, b"\0")) for f in frames], np.uint8),
            ],
            dtype=_FIELDS,
        )
        src = Source(bus, bus, "", v4c.SOURCE_BUS, v4c.BUS_TYPE_CAN)
        sig = Signal(samples, t, name="CAN_DataFrame", source=src)
        mdf.append([sig], acq_name=bus, acq_source=src, common_timebase=True)
    mdf.save(path, overwrite=True)
    mdf.close()
    return path


def _twins(tmp_path: Path) -> tuple[list[str], Path, Path]:
    """Candump lines of a drive, written as the reference folder, and an empty folder for the MF4."""
    lines = candump_lines(make_drive(START.timestamp(), 120), rate_hz=2)
    ref = write_text(tmp_path / "candump" / "leaf02" / "drive.log", lines).parent
    vd = tmp_path / "mf4" / "leaf02"
    vd.mkdir(parents=True)
    return lines, ref, vd


def test_mf4_one_bus_equals_candump(tmp_path: Path) -> None:
    lines, ref, vd = _twins(tmp_path)
    write_mf4(vd / "drive.mf4", {"CAN1": frames_of(lines)})
    # asammdf itself sees the file as a bus log (the bus-logging flag on the channel group)
    with MDF(vd / "drive.mf4") as m:
        assert m.groups[0].channel_group.flags & v4c.FLAG_CG_BUS_EVENT
    assert_same_telemetry(build_day(vd, DAY), build_day(ref, DAY), "mf4")


def test_mf4_two_buses_equals_candump(tmp_path: Path) -> None:
    """Loggers write one CAN_DataFrame group per bus; each group's ids must stay with its payloads."""
    lines, ref, vd = _twins(tmp_path)
    frames = frames_of(lines)
    write_mf4(
        vd / "drive.mf4",
        {
            "CAN1": [f for f in frames if f[1] in (0x1DB, 0x1DC, 0x55B)],
            "CAN2": [f for f in frames if f[1] not in (0x1DB, 0x1DC, 0x55B)],
        },
    )
    fr, counts, issues = read_mf4(vd / "drive.mf4", "drive.mf4", None)
    assert issues == [] and counts["frames_read"] == len(frames)
    assert np.all(np.diff(fr.ts_us) >= 0)  # the two buses merged into one clock order
    assert_same_telemetry(build_day(vd, DAY), build_day(ref, DAY), "mf4")


def test_mf4_without_bus_logging_is_refused(tmp_path: Path) -> None:
    """A measurement MF4 (decoded signals, no CAN_DataFrame) is refused with what is expected."""
    vd = tmp_path / "leaf02"
    vd.mkdir()
    mdf = MDF(version="4.10")
    mdf.header.start_time = START
    t = np.arange(10, dtype=np.float64)
    mdf.append([Signal(np.full(10, 50.0), t, name="VehicleSpeed", unit="km/h")])
    mdf.save(vd / "signals.mf4", overwrite=True)
    mdf.close()
    fr, _, issues = read_mf4(vd / "signals.mf4", "signals.mf4", None)
    assert len(fr) == 0
    assert [(i.severity, i.message) for i in issues] == [
        (
            "error",
            "MF4 file has no CAN bus logging channels (CAN_DataFrame.ID / .DataBytes); "
            "expected a raw CAN log",
        )
    ]
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == []
    r = build_telemetry_day(vd, cfg, DAY)
    assert r.table.num_rows == 0
    # the day build names the file and says why, instead of skipping it silently
    assert [(i.file, i.severity, i.message) for i in r.issues] == [
        ("signals.mf4", "error", f"refused: {issues[0].message}")
    ]
