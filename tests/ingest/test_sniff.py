"""``registry.sniff`` per format and per refusal, on the tiny files the other tests' generators write."""

from __future__ import annotations

import gzip
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path

import can
import openpyxl
import pytest

from pipelines.ingest.formats import registry
from pipelines.ingest.formats.leafspy import HEADER_155

from .leafgen import candump_lines, frames_of, make_drive, nmea_lines, write_text
from .test_mf4 import write_mf4
from .test_pythoncan_formats import write_bus_log

T0 = datetime(2013, 3, 5, 8, 0, tzinfo=UTC).timestamp()
LINES = candump_lines(make_drive(T0, 5), rate_hz=1)
LEAFSPY_ROW = "07/01/2014 09:30:00," + ",".join(["0"] * 154)  # Date/Time first, local clock
TUM_HEADER = "Time [s];Velocity [km/h];Battery Voltage [V];Battery Current [A];SoC [%]"
SCREEN = (
    "plain candump screen output ('can0  1DB   [8]  ...') has no timestamps; "
    "expected 'candump -L' lines like '(1357045200.123456) can0 1DB#...'"
)


def _python_can(writer: type, suffix: str) -> Callable[[Path], Path]:
    def write(d: Path) -> Path:
        write_bus_log(writer(str(d / f"drive.{suffix}")), LINES)
        return d / f"drive.{suffix}"

    return write


def _mf4(d: Path) -> Path:
    return write_mf4(d / "drive.mf4", {"CAN1": frames_of(LINES)})


def _sheet(d: Path, head: list[str], name: str) -> Path:
    wb = openpyxl.Workbook()
    wb.active.append(head)
    wb.active.append(["TripA01", "2019-06-28_10-00-00"])
    wb.save(d / name)
    return d / name


def _bytes(name: str, data: bytes) -> Callable[[Path], Path]:
    def write(d: Path) -> Path:
        (d / name).write_bytes(data)
        return d / name

    return write


def _text(name: str, lines: list[str], gz: bool = False) -> Callable[[Path], Path]:
    return lambda d: write_text(d / name, lines, gz=gz)


def _cut_gzip(d: Path) -> Path:
    raw = gzip.compress(("\n".join(LINES) + "\n").encode())
    (d / "cut.log.gz").write_bytes(raw[:12] + b"\xff" * 40)  # the deflate stream is garbage at once
    return d / "cut.log.gz"


def _folder(d: Path) -> Path:
    (d / "a_folder.log").mkdir()
    return d / "a_folder.log"


# (case, writer, expected (format, note)); a note None means recognised.
CASES: list[tuple[str, Callable[[Path], Path], tuple[str | None, str | None]]] = [
    ("candump", _text("a.log", LINES), ("candump", None)),
    ("candump_gzip", _text("a.log.gz", LINES, gz=True), ("candump", None)),
    ("candump_screen", _text("s.log", ["  can0  1DB   [8]  AA BB CC DD EE FF 00 11"] * 5), (None, SCREEN)),
    ("asc", _python_can(can.ASCWriter, "asc"), ("asc", None)),
    ("blf", _python_can(can.BLFWriter, "blf"), ("blf", None)),
    ("trc", _python_can(can.TRCWriter, "trc"), ("trc", None)),
    ("mf4", _mf4, ("mf4", None)),
    ("leafspy", _text("Log_X_1.csv", [",".join(HEADER_155), LEAFSPY_ROW]), ("leafspy", None)),
    ("leafspy_headerless", _text("Log_X_2.csv", [LEAFSPY_ROW]), ("leafspy", None)),
    ("tum_i3", _text("TripA01.csv.gz", [TUM_HEADER, "0.0;0;380;-10;90"], gz=True), ("tum_i3", None)),
    ("nmea", _text("a.nmea", nmea_lines(make_drive(T0, 3))), ("nmea", None)),
    ("tum_overview", _text("overview.csv", ["Trip,Date,Distance [km]", "TripA01,2019-06-28_10-00-00,1.0"]), ("tum_overview", None)),
    ("tum_overview_xlsx", lambda d: _sheet(d, ["Trip", "Date"], "Overview.xlsx"), ("tum_overview", None)),
    ("xlsx_not_the_sheet", lambda d: _sheet(d, ["Name", "Value"], "notes.xlsx"), (None, "a spreadsheet that is not the TUM overview")),
    ("empty", _bytes("empty.log", b""), (None, "empty file or unreadable gzip")),
    ("damaged_gzip", _cut_gzip, (None, "empty file or unreadable gzip")),
    ("unrecognised", _bytes("notes.bin", bytes(range(256)) * 4), (None, registry.UNRECOGNISED)),
]  # fmt: skip


@pytest.mark.parametrize(("writer", "expected"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_sniff(
    tmp_path: Path, writer: Callable[[Path], Path], expected: tuple[str | None, str | None]
) -> None:
    assert registry.sniff(writer(tmp_path)) == expected


def test_sniff_unreadable_says_why(tmp_path: Path) -> None:
    fmt, note = registry.sniff(_folder(tmp_path))
    assert fmt is None and note is not None and note.startswith("cannot read (")


def test_every_format_has_a_case_and_a_place_in_the_sniff_order() -> None:
    assert {c[2][0] for c in CASES} - {None} == set(registry.FORMATS)
    assert sorted(registry.SNIFF_ORDER) == sorted(registry.FORMATS)
