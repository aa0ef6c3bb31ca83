"""The publisher's ``Overview.xlsx`` gives TUM trips the same start times and telemetry as ``overview.csv``."""

from __future__ import annotations

import csv
import shutil
from datetime import date
from pathlib import Path

import openpyxl
import polars as pl
import pytest
from polars.testing import assert_frame_equal

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config
from pipelines.ingest.formats.registry import sniff
from pipelines.ingest.formats.tum import find_overview, parse_overview_date, read_overview, trip_start

# A03 and A04 follow each other on 2019-06-28 (hyphen dates); B03 is dated 2019_12_08_09-38-26.
TRIPS = ["TripA03", "TripA04", "TripB03"]
DAYS = [date(2019, 6, 28), date(2019, 12, 8)]


def _cell(column: str, value: str) -> object:
    """What Excel holds: numbers as numbers, empty cells as None, dates and text as the text."""
    if value == "":
        return None
    if column in ("Trip", "Date"):
        return value
    try:
        return float(value)
    except ValueError:
        return value


def write_overview_xlsx(csv_path: Path, xlsx_path: Path, real_datetime_trip: str | None = None) -> None:
    """The CSV sheet as an .xlsx; ``real_datetime_trip`` gets its Date as an Excel datetime cell."""
    with open(csv_path, encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    wb = openpyxl.Workbook()
    ws = wb.active
    ws.title = "Overview"
    ws.append(rows[0])
    for r in rows[1:]:
        cells = [_cell(c.strip(), v) for c, v in zip(rows[0], r, strict=True)]
        if r[0] == real_datetime_trip:
            cells[1] = parse_overview_date(r[1]).replace(tzinfo=None)  # Excel stores naive local time
        ws.append(cells)
    wb.save(xlsx_path)


def _vehicle(root: Path, tum_dir: Path, trips: list[str]) -> Path:
    vd = root / "i3"
    vd.mkdir(parents=True)
    for t in trips:
        shutil.copyfile(tum_dir / f"{t}.csv.gz", vd / f"{t}.csv.gz")
    (vd / "vehicle.toml").write_text('timezone = "Europe/Berlin"\n')
    return vd


def _telemetry(vd: Path) -> pl.DataFrame:
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == DAYS
    out = []
    for d in DAYS:
        r = build_telemetry_day(vd, cfg, d)
        assert [i for i in r.issues if i.severity == "error"] == [], r.issues
        out.append(pl.from_arrow(r.table))
    return pl.concat(out)


@pytest.mark.parametrize("real_datetime_trip", [None, "TripA04"])
def test_xlsx_overview_equals_csv(tmp_path: Path, tum_dir: Path, real_datetime_trip: str | None) -> None:
    ref = _vehicle(tmp_path / "csv", tum_dir, TRIPS)
    shutil.copyfile(tum_dir / "overview.csv", ref / "overview.csv")
    vd = _vehicle(tmp_path / "xlsx", tum_dir, TRIPS)
    write_overview_xlsx(tum_dir / "overview.csv", vd / "Overview.xlsx", real_datetime_trip)

    assert sniff(vd / "Overview.xlsx") == ("tum_overview", None)
    assert find_overview(vd) == vd / "Overview.xlsx"
    assert_frame_equal(read_overview(vd / "Overview.xlsx"), read_overview(ref / "overview.csv"))
    for t in TRIPS:
        assert trip_start(vd / f"{t}.csv.gz", vd) == trip_start(ref / f"{t}.csv.gz", ref), t
    # the underscore spelling, read from the sheet: 09:38:26 CET
    b03 = read_overview(vd / "Overview.xlsx").filter(pl.col("trip") == "TripB03")["start_utc"][0]
    assert str(b03) == "2019-12-08 08:38:26+00:00"

    got, want = _telemetry(vd), _telemetry(ref)
    assert got.height > 1000 and got["source_trip"].n_unique() == len(TRIPS)
    assert_frame_equal(got, want)


def test_xlsx_that_is_not_the_overview_is_refused(tmp_path: Path) -> None:
    """A spreadsheet without Trip/Date columns is not taken for the sheet."""
    wb = openpyxl.Workbook()
    wb.active.append(["Name", "Value"])
    wb.active.append(["a", 1])
    wb.save(tmp_path / "notes.xlsx")
    assert sniff(tmp_path / "notes.xlsx") == (None, "a spreadsheet that is not the TUM overview")
