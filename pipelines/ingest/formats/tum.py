"""TUM BMW i3 trips (IEEE DataPort, Steinstraeter et al.): one ``;``-separated file per trip.

Each file is 10 Hz rows with a relative clock (``Time [s]`` from the trip start), latin-1, CRLF.
The absolute start comes from the publisher's overview sheet (``Overview.xlsx`` or its CSV
conversion) in the vehicle folder, local Munich time; one file is one trip (``source_trip`` = its
row in the sheet). The battery current is negative while discharging in the source; everything
this module returns uses the project's convention, **+ = discharge**.

Two formats live here: ``tum_i3`` (a trip file, decoded samples) and ``tum_overview`` (the sheet,
a side file that gives the trips their clock).
"""

from __future__ import annotations

import gzip
import io
import re
from datetime import datetime
from functools import lru_cache
from pathlib import Path
from zoneinfo import ZoneInfo

import polars as pl

from pipelines.ingest.errors import IngestError, IngestIssue
from pipelines.ingest.formats.textio import read_bytes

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


def file_energy_kwh(path: Path) -> float:
    """The battery energy of a whole TUM file, kWh: the trapezoid of V·I over its own 10 Hz rows.

    The reference a trip built from the file must meet (the publisher's trip is the file).
    """
    df = read_tum_trip(path)
    t = df["time_s"].to_numpy()
    p = (df["battery_voltage_v"] * df["battery_current_a"]).fill_null(0).to_numpy()
    return float(((p[1:] + p[:-1]) / 2 * (t[1:] - t[:-1])).sum()) / 3.6e6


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


def find_overview(vehicle_dir: Path) -> Path | None:
    """The overview sheet in the vehicle folder: ``Overview.xlsx`` preferred, else a CSV conversion."""
    cands = sorted(Path(vehicle_dir).rglob("*"), key=lambda p: (p.suffix.lower() != ".xlsx", p.name))
    for p in cands:
        if (
            p.is_file()
            and p.suffix.lower() in (".xlsx", ".csv")
            and "overview" in p.name.lower()
            and is_overview(p)
        ):
            return p
    for p in cands:
        if p.is_file() and p.suffix.lower() in (".xlsx", ".csv") and is_overview(p):
            return p
    return None


@lru_cache(maxsize=16)
def _overview_cached(path: Path, mtime_ns: int) -> pl.DataFrame:
    return read_overview(path)


def overview(vehicle_dir: Path) -> pl.DataFrame:
    """The overview sheet of the folder; raises :class:`IngestError` if there is none."""
    p = find_overview(vehicle_dir)
    if p is None:
        raise IngestError(
            "(vehicle folder)",
            "TUM i3 trip files have no absolute clock: expected the publisher's overview sheet "
            "(Overview.xlsx or overview.csv with Trip and Date columns) in the vehicle folder",
        )
    return _overview_cached(p, p.stat().st_mtime_ns)


def trip_start(path: Path, vehicle_dir: Path) -> tuple[int, int]:
    """(start UTC µs, trip index in the sheet) of one trip file."""
    ov = overview(vehicle_dir)
    name = trip_name(path)
    hit = ov.with_row_index("idx").filter(pl.col("trip") == name)
    if hit.height == 0:
        raise IngestError(
            Path(path).relative_to(vehicle_dir).as_posix(),
            f"trip {name!r} is not in the overview sheet; expected a row with Trip = {name}",
        )
    start = hit["start_utc"][0]
    return int(start.timestamp() * 1_000_000), int(hit["idx"][0])


def tum_span(path: Path, vehicle_dir: Path) -> tuple[int, int]:
    """UTC span of a trip file (start from the sheet, end from the last relative time)."""
    start, _ = trip_start(path, vehicle_dir)
    df = read_tum_trip(path)
    return start, start + int(float(df["time_s"].max()) * 1e6)  # type: ignore[arg-type]


def tum_samples(path: Path, vehicle_dir: Path) -> pl.DataFrame:
    """Raw rows with absolute ``ts_us``, power and ``source_trip``, ready for resampling."""
    start, idx = trip_start(path, vehicle_dir)
    df = read_tum_trip(path)
    return df.with_columns(
        (pl.lit(start) + (pl.col("time_s") * 1e6).round().cast(pl.Int64)).alias("ts_us"),
        (pl.col("battery_voltage_v") * pl.col("battery_current_a") / 1000).alias("battery_power_kw"),
        ((pl.col("heating_power_kw").fill_null(0) > 0) | (pl.col("aircon_power_kw").fill_null(0) > 0)).alias(
            "hvac_on"
        ),
        (pl.col("heating_power_kw") * 1000).alias("heater_power_w"),
        pl.lit(idx, dtype=pl.Int32).alias("source_trip"),
    )


def read(
    path: Path, name: str, vehicle_dir: Path, tz: ZoneInfo
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """:func:`tum_samples` with the registry's reader arguments; a trip the sheet cannot date is an
    error issue (the sheet's clock is Munich time whatever ``tz`` says)."""
    try:
        df = tum_samples(path, vehicle_dir)
    except IngestError as exc:
        return pl.DataFrame(), {}, [exc.issue()]
    return df, {"frames_read": df.height}, []


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """:func:`tum_span` with the registry's span arguments."""
    return tum_span(path, vehicle_dir)


def recognise(path: Path, head: bytes, first_line: str) -> bool:
    """A TUM trip file (its header)."""
    return is_tum_header(first_line)


def recognise_sheet(path: Path, head: bytes, first_line: str) -> bool | str:
    """The overview sheet: a spreadsheet (decided by opening it, its content is a zip) or its CSV."""
    if path.suffix.lower() == ".xlsx":
        return True if is_overview(path) else "a spreadsheet that is not the TUM overview"
    return first_line.startswith("Trip,Date,")
