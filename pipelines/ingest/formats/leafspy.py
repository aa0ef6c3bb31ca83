"""Leaf Spy Pro CSV logs (OBD-II dongle + phone GPS), see ../shared/docs/leafspy-format.md.

One row about every 5 s. Layouts of 155, 158, 159 or 160 columns; continuation files (``_2``)
may have no header (then the 155-column layout); a header can reappear part-way with another
layout; trailing commas and corrupt lines with far too many fields happen. The VIN column and
the VIN in the file name never leave this module.
"""

from __future__ import annotations

import re
from datetime import datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import polars as pl

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.formats.textio import read_bytes
from pipelines.ingest.frames import bulk_span

_HEAD = (
    "Date/Time,Lat,Long,Elv,Speed,Gids,SOC,AHr,Pack Volts,Pack Amps,Max CP mV,Min CP mV,Avg CP mV,CP mV Diff,"
    "Judgment Value,Pack T1 F,Pack T1 C,Pack T2 F,Pack T2 C,Pack T3 F,Pack T3 C,Pack T4 F,Pack T4 C"
)
_TAIL = (
    "12v Bat Amps,VIN,Hx,12v Bat Volts,Odo(km),QC,L1/L2,TP-FL,TP-FR,TP-RR,TP-RL,Ambient,SOH,RegenWh,BLevel,"
    "epoch time,Motor Pwr(100w),Aux Pwr(100w),A/C Pwr(250w),A/C Comp(0.1MPa),Est Pwr A/C(50w),Est Pwr Htr(250w),"
    "Plug State,Charge Mode,OBC Out Pwr,Gear,HVolt1,HVolt2,GPS Status,Power SW,BMS,OBC,Debug,Motor Temp,"
    "Inverter 2 Temp,Inverter 4 Temp"
)
HEADER_155: tuple[str, ...] = (*_HEAD.split(","), *(f"CP{i}" for i in range(1, 97)), *_TAIL.split(","))
EXTRA = (" Speed1", " Speed2", "Wiper Status", "Torque Nm")
LAYOUTS = {
    155: HEADER_155,
    158: HEADER_155 + EXTRA[:3],
    159: HEADER_155 + EXTRA,
    160: (*HEADER_155, *EXTRA, "extra160"),
}
_MISSING = {"", "na", "none", "n/a", "nan"}
_VIN_IN_NAME = re.compile(r"(Log_)[A-Za-z0-9]{6,17}(_)")
_HEADER_START = "Date/Time,Lat,Long"
_ROW_START = re.compile(rb"^\d{1,2}/\d{1,2}/\d{4} \d{1,2}:\d{2}:\d{2},")  # a headerless continuation file


def redact_name(name: str) -> str:
    """A Leaf Spy file name with the VIN part replaced (for tables and reports)."""
    return _VIN_IN_NAME.sub(r"\1<vin>\2", name)


def _degmin(s: str | None) -> float | None:
    """``9 56.29469`` -> 9.938245, ``-84 6.17203`` -> -84.102867 (sign on the degrees)."""
    if s is None:
        return None
    parts = s.split()
    try:
        if len(parts) == 2:
            deg = float(parts[0])
            val = abs(deg) + float(parts[1]) / 60
            return -val if parts[0].startswith("-") else val
        return float(s)
    except ValueError:
        return None


# A row with more fields than its header carries the app's newer columns at the end (a 155-field header
# with 158-field rows); far more than that is a corrupt line. Fewer fields are read by the columns they
# have, down to the battery's (Date/Time ... Pack Amps, the first 10).
MAX_EXTRA_FIELDS = 10
MIN_FIELDS = 10


def _layout_for(header: tuple[str, ...], n: int) -> tuple[str, ...] | None:
    """The column names of a row of ``n`` fields under ``header``; None for a corrupt line."""
    if n == len(header):
        return header
    if n < len(header):
        return header[:n] if n >= MIN_FIELDS else None
    if n - len(header) > MAX_EXTRA_FIELDS:
        return None
    known = LAYOUTS.get(n)
    if known is not None and known[: len(header)] == header:
        return known
    return (*header, *(f"extra{k}" for k in range(len(header) + 1, n + 1)))


def _split_rows(
    text: str, name: str, issues: list[IngestIssue]
) -> list[tuple[int, tuple[str, ...], list[str]]]:
    """(line number, column names, fields) per data row; headers switch the layout.

    Rows whose field count differs from the header are read by the columns they have (named in a
    warning); only lines with far too many or too few fields are skipped, each named by line.
    """
    header: tuple[str, ...] | None = None
    out = []
    bad: list[int] = []
    other: dict[int, list[int]] = {}  # field count -> lines read with it
    for no, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.split(",")
        if fields[0].strip() == "Date/Time":
            while fields and fields[-1].strip() == "":
                fields.pop()
            header = tuple(fields)
            continue
        if fields and fields[-1] == "":
            fields = fields[:-1]  # trailing comma
        if header is None:
            layout = _layout_for(LAYOUTS.get(len(fields), HEADER_155), len(fields))
        else:
            layout = _layout_for(header, len(fields))
            if layout is not None and len(fields) != len(header):
                other.setdefault(len(fields), []).append(no)
        if layout is None:
            bad.append(no)
            continue
        out.append((no, layout, fields))
    if bad:
        shown = ", ".join(str(b) for b in bad[:5])
        issues.append(
            IngestIssue(
                name,
                bad[0],
                "warning",
                f"{len(bad)} line(s) with a wrong number of fields were skipped (lines {shown})",
            )
        )
    for n, lines in sorted(other.items()):
        issues.append(
            IngestIssue(
                name,
                lines[0],
                "warning",
                f"{len(lines)} row(s) of {n} fields under a header of {len(header or ())} were read by the "
                f"columns they have (from line {lines[0]})",
            )
        )
    return out


_DATE_ORDERS = ("%m/%d/%Y %H:%M:%S", "%d/%m/%Y %H:%M:%S")  # Leaf Spy's US order first, then European


def _date_order(rows: list[tuple[int, tuple[str, ...], list[str]]], tz: ZoneInfo) -> str:
    """The file's date order: the one its epoch column agrees with, else the one a day > 12 proves, else US."""
    firsts, seconds = [], []
    for _, layout, f in rows:
        get = dict(zip(layout, f, strict=False)).get
        stamp = str(get("Date/Time") or "").strip()
        parts = stamp.split(" ")[0].split("/")
        if len(parts) != 3 or not (parts[0].isdigit() and parts[1].isdigit()):
            continue
        epoch = _num(get("epoch time"))
        if epoch is not None and epoch > 946_684_800 and parts[0] != parts[1]:
            for fmt in _DATE_ORDERS:
                try:
                    t = datetime.strptime(stamp, fmt).replace(tzinfo=tz).timestamp()
                except ValueError:
                    continue
                if abs(t - epoch) < 86_400:
                    return fmt
        firsts.append(int(parts[0]))
        seconds.append(int(parts[1]))
    if any(x > 12 for x in firsts) and not any(x > 12 for x in seconds):
        return _DATE_ORDERS[1]
    return _DATE_ORDERS[0]


def _num(v: str | None) -> float | None:
    if v is None or v.strip().lower() in _MISSING:
        return None
    try:
        return float(v)
    except ValueError:
        return None


def read_leafspy(
    path: Path, name: str, tz: ZoneInfo
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """Rows with ``ts_us`` (UTC), battery, speed, position, SOC/GIDs, ambient °C, HVAC, plug state."""
    issues: list[IngestIssue] = []
    try:
        text = read_bytes(path).decode("utf-8", "replace")
    except (OSError, EOFError) as exc:
        return pl.DataFrame(), {}, [IngestIssue(name, None, "error", f"cannot read the file ({exc})")]
    rows = _split_rows(text, name, issues)
    order = _date_order(rows, tz)
    recs = []
    bad_time: list[int] = []
    for no, layout, f in rows:
        get = dict(zip(layout, f, strict=True)).get
        epoch = _num(get("epoch time"))
        ts = None
        if epoch is not None and epoch > 946_684_800:
            ts = int(epoch * 1e6)
        else:
            try:
                ts = int(
                    datetime.strptime(str(get("Date/Time")).strip(), order).replace(tzinfo=tz).timestamp()
                    * 1e6
                )
            except ValueError:
                bad_time.append(no)
                continue
        soc = _num(get("SOC"))
        amb_f = _num(get("Ambient"))
        htr = _num(get("Est Pwr Htr(250w)"))
        ac = _num(get("A/C Pwr(250w)"))
        plug = _num(get("Plug State"))
        lat, lon = _degmin(get("Lat")), _degmin(get("Long"))
        ahr, soh = _num(get("AHr")), _num(get("SOH"))
        recs.append(
            {
                "ts_us": ts,
                "line": no,
                "battery_voltage_v": _num(get("Pack Volts")),
                "battery_current_a": _num(get("Pack Amps")),  # already + = discharge
                "speed_can_kmh": _num(get("Speed")),
                "gids": _num(get("Gids")),
                "soc_pct": None if soc is None else soc / 10_000,
                "ambient_c": None if amb_f is None else (amb_f - 32) * 5 / 9,
                "heater_power_w": None if htr is None else htr * 250,
                "hvac_on": bool((htr or 0) > 0 or (ac or 0) > 0),
                "plugged": bool((plug or 0) > 0),
                "lat": lat,
                "lon": lon,
                "alt_m": _num(get("Elv")),
                # the pack's capacity when new (Ah), the evidence of which Leaf this is
                "pack_ah": None if not ahr else ahr / 1e4 / (soh / 100 if soh and soh > 1.5 else 1.0),
            }
        )
    if bad_time:
        issues.append(
            IngestIssue(
                name, bad_time[0], "warning", f"{len(bad_time)} row(s) without a readable time were skipped"
            )
        )
    schema = {
        "ts_us": pl.Int64, "line": pl.Int64, "battery_voltage_v": pl.Float64, "battery_current_a": pl.Float64,
        "speed_can_kmh": pl.Float64, "gids": pl.Float64, "soc_pct": pl.Float64, "ambient_c": pl.Float64,
        "heater_power_w": pl.Float64, "hvac_on": pl.Boolean, "plugged": pl.Boolean, "lat": pl.Float64,
        "lon": pl.Float64, "alt_m": pl.Float64, "pack_ah": pl.Float64,
    }  # fmt: skip
    df = pl.DataFrame(recs, schema=schema)
    fix = (
        pl.col("lat").is_not_null()
        & pl.col("lon").is_not_null()
        & ~((pl.col("lat") == 0) & (pl.col("lon") == 0))
    )
    df = df.with_columns(
        fix.alias("gps_fix"),
        (pl.col("battery_voltage_v") * pl.col("battery_current_a") / 1000).alias("battery_power_kw"),
    )
    return (
        df,
        {"frames_read": len(rows), "corrupt_line": _skipped_lines(issues)},
        issues,
    )


def _skipped_lines(issues: list[IngestIssue]) -> int:
    """Lines skipped for their field count (the number each such warning states)."""
    return sum(int(i.message.split(" ", 1)[0]) for i in issues if "wrong number of fields" in i.message)


def read(
    path: Path, name: str, vehicle_dir: Path, tz: ZoneInfo
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """:func:`read_leafspy` with the registry's reader arguments (the phone's clock is local: ``tz``)."""
    return read_leafspy(path, name, tz)


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """UTC span (µs) of the bulk of the file's rows (read whole: a log is a few thousand rows; a phone
    clock gone wild on a few rows is left out, ``frames.bulk_span``)."""
    df, _, _ = read_leafspy(path, path.relative_to(vehicle_dir).as_posix(), tz)
    return bulk_span(df["ts_us"].to_numpy()) if df.height else (None, None)


def recognise(path: Path, head: bytes, first_line: str) -> bool:
    """The Leaf Spy header, or a first row of a headerless continuation file."""
    return first_line.startswith(_HEADER_START) or bool(_ROW_START.match(head))
