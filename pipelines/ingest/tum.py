"""TUM BMW i3 trips (IEEE DataPort, Steinstraeter et al.): one ``;``-separated file per trip.

Each file is 10 Hz rows with a relative clock (``Time [s]`` from the trip start), latin-1, CRLF.
The absolute start comes from the publisher's overview sheet (``Overview.xlsx`` or its CSV
conversion), local Munich time. The battery current is negative while discharging in the source;
everything this module returns uses the project's convention, **+ = discharge**.
"""

from __future__ import annotations

import gzip
import io
import re
from datetime import datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import polars as pl

from pipelines.ingest.errors import IngestError

TUM_TZ = ZoneInfo("Europe/Berlin")

# Output column -> exact header (after stripping) in the source. Stripping matters: one B header
# carries "Temperature Vent right [°C]" twice, once with a trailing space.
_COLUMNS = {
    "time_s": "Time [s]",
    "speed_kmh": "Velocity [km/h]",
    "elevation_m": "Elevation [m]",
    "battery_voltage_v": "Battery Voltage [V]",
    "battery_current_a": "Battery Current [A]",
    "ambient_c": "Ambient Temperature [°C]",
    "heating_power_kw": "Heating Power CAN [kW]",
    "aircon_power_kw": "AirCon Power [kW]",
    "accel_mps2": "Longitudinal Acceleration [m/s^2]",
    "soc_pct": "SoC [%]",
}
_REQUIRED = ("time_s", "speed_kmh", "battery_voltage_v", "battery_current_a")
_DATE_RE = re.compile(r"^\s*(\d{4})[-_](\d{2})[-_](\d{2})[_ T](\d{2})[-:](\d{2})[-:](\d{2})\s*$")


def read_bytes(path: Path) -> bytes:
    """Whole file content, gunzipped when it starts with the gzip magic."""
    raw = Path(path).read_bytes()
    return gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw


def is_tum_header(first_line: str) -> bool:
    """Whether a first line is a TUM trip header."""
    return first_line.startswith("Time [s];") and "Battery Current [A]" in first_line


def read_tum_trip(path: Path) -> pl.DataFrame:
    """Raw 10 Hz rows of one TUM trip file (``.csv`` or ``.csv.gz``).

    Columns: ``time_s, speed_kmh, elevation_m, battery_voltage_v, battery_current_a``
    (**+ = discharge**, the source's sign flipped), ``ambient_c, heating_power_kw,
    aircon_power_kw, accel_mps2, soc_pct``; all Float64, nulls where the source is empty.
    Raises :class:`IngestError` when the file is not a TUM trip.
    """
    path = Path(path)
    try:
        text = read_bytes(path).decode("latin-1")
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise IngestError(path.name, f"cannot read the file ({exc})") from None
    header, _, body = text.partition("\n")
    if not is_tum_header(header):
        raise IngestError(path.name, "not a TUM i3 trip: expected a header starting 'Time [s];'", 1)
    names = [h.strip() for h in header.rstrip("\r").split(";")]
    index: dict[str, int] = {}
    for out, src in _COLUMNS.items():
        if src in names:
            index[out] = names.index(src)  # first occurrence
    missing = [_COLUMNS[c] for c in _REQUIRED if c not in index]
    if missing:
        raise IngestError(path.name, f"TUM trip header lacks {missing}", 1)
    df = pl.read_csv(
        io.BytesIO(body.encode("utf-8")),
        separator=";",
        has_header=False,
        new_columns=[f"c{i}" for i in range(len(names))],
        schema_overrides={f"c{i}": pl.String for i in range(len(names))},
        truncate_ragged_lines=True,
    )
    out = []
    for col in _COLUMNS:
        if col in index:
            expr = pl.col(f"c{index[col]}").str.strip_chars().cast(pl.Float64, strict=False)
        else:
            expr = pl.lit(None, dtype=pl.Float64)
        if col == "battery_current_a":
            expr = -expr  # source: negative while discharging
        out.append(expr.alias(col))
    return df.select(out).filter(pl.col("time_s").is_not_null())


def parse_overview_date(value: object) -> datetime:
    """A sheet ``Date`` (``YYYY-MM-DD_HH-MM-SS`` or ``YYYY_MM_DD_HH-MM-SS``, or a real datetime
    from Excel) as an aware datetime in Europe/Berlin."""
    if isinstance(value, datetime):
        return value.replace(tzinfo=TUM_TZ) if value.tzinfo is None else value
    m = _DATE_RE.match(str(value))
    if not m:
        raise ValueError(f"date {value!r} is not YYYY-MM-DD_HH-MM-SS")
    y, mo, d, h, mi, s = (int(g) for g in m.groups())
    return datetime(y, mo, d, h, mi, s, tzinfo=TUM_TZ)


def _overview_rows(path: Path) -> list[dict[str, object]]:
    if path.suffix.lower() == ".xlsx":
        import openpyxl  # lazy: only TUM users need it

        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
        try:
            rows = list(wb.worksheets[0].iter_rows(values_only=True))
        finally:
            wb.close()
        if not rows:
            return []
        head = [str(h).strip() if h is not None else "" for h in rows[0]]
        return [dict(zip(head, r, strict=False)) for r in rows[1:] if r and r[0] is not None]
    df = pl.read_csv(path, infer_schema=False)
    return df.rename({c: c.strip() for c in df.columns}).to_dicts()


def is_overview(path: Path) -> bool:
    """Whether a file is the TUM overview sheet (CSV or XLSX with ``Trip`` and ``Date`` columns)."""
    try:
        if path.suffix.lower() == ".xlsx":
            rows = _overview_rows(path)
            return bool(rows) and "Trip" in rows[0] and "Date" in rows[0]
        with open(path, encoding="utf-8", errors="replace") as fh:
            head = fh.readline()
        return head.startswith("Trip,Date,")
    except Exception:  # recognition must never raise
        return False


def read_overview(path: Path) -> pl.DataFrame:
    """The overview sheet as ``trip`` (e.g. ``TripA01``), ``start_utc`` (datetime[us, UTC]),
    ``distance_km``, ``duration_min``. Raises :class:`IngestError` naming the bad row."""
    path = Path(path)
    rows = _overview_rows(path)
    out: list[dict[str, object]] = []
    for i, r in enumerate(rows, start=2):
        trip = str(r.get("Trip") or "").strip()
        if not trip:
            continue
        try:
            start = parse_overview_date(r.get("Date"))
        except ValueError as exc:
            raise IngestError(path.name, str(exc), i) from None

        def num(key: str, r: dict[str, object] = r) -> float | None:
            v = r.get(key)
            try:
                return None if v in (None, "") else float(v)  # type: ignore[arg-type]
            except (TypeError, ValueError):
                return None

        out.append(
            {
                "trip": trip,
                "start_utc": start.astimezone(ZoneInfo("UTC")),
                "distance_km": num("Distance [km]"),
                "duration_min": num("Duration [min]"),
            }
        )
    return pl.DataFrame(
        out,
        schema={
            "trip": pl.String,
            "start_utc": pl.Datetime("us", "UTC"),
            "distance_km": pl.Float64,
            "duration_min": pl.Float64,
        },
    )


def trip_name(path: Path) -> str:
    """``TripA01`` from ``TripA01.csv`` / ``TripA01.csv.gz``."""
    name = Path(path).name
    for suffix in (".gz", ".csv", ".txt"):
        if name.lower().endswith(suffix):
            name = name[: -len(suffix)]
    return name
