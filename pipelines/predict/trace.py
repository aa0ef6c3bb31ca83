"""A speed trace (time, speed, altitude; optionally ambient and HVAC) → the pipeline's trip and segment rows.

Nothing here computes a regressor. The trace is turned into telemetry rows the way ingest turns a logger
day into ``telemetry_1hz`` (1-second bins with :func:`pipelines.ingest.resample.resample`, then
:func:`pipelines.ingest.derive.derive` for step distance, lapses and the altitude smoothed along distance),
written as a temporary Parquet file, and the warehouse's own SQL (``sql/telemetry_steps.sql``,
``sql/trips.sql``, ``sql/segments.sql``) runs on it in an in-memory DuckDB with the pipeline's trip rules.
So a trace cut from the lake gives back the ``trips`` and ``segments`` rows of that trip.

Trace columns (CSV with a header, or Parquet):

* ``time``: ISO timestamps (naive = UTC) or seconds (numbers, counted from 2000-01-01T00:00:00Z);
* ``speed_kmh``: km/h, ≥ 0;
* ``altitude_m``: raw altitude (GPS), smoothed like ingest does; or ``alt_smooth_m``: already smoothed
  (a slice of the lake), used as it is;
* optional ``ambient_c`` (°C) and ``hvac_on`` (true/false, 1/0); without them the caller gives one value
  for the whole trace.

Sub-second samples are averaged into 1-second bins (as ingest does); steps longer than 1 s are kept as
they are and count as lapses above 3 s, exactly as in the pipeline (the models were fitted on 1 Hz data).
"""

from __future__ import annotations

import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipelines.ingest.derive import derive
from pipelines.ingest.resample import ANY, MEAN, last, resample
from pipelines.warehouse.rules import DEFAULT_RULES, SEGMENT_MINUTES, TripRules
from pipelines.warehouse.runner import install_macros, run_sql

__all__ = ["TraceRegressors", "read_trace", "trace_regressors", "trace_telemetry"]

TRACE_EPOCH = pd.Timestamp("2000-01-01T00:00:00Z")  # numeric times count seconds from here
VEHICLE_ID = "trace"
_ALIASES = {"ts": "time", "t": "time", "time_s": "time", "speed": "speed_kmh", "alt_m": "altitude_m"}


@dataclass
class TraceRegressors:
    """The trip (one row of ``trips`` columns) and its segments, as the warehouse SQL computed them."""

    trip: pd.DataFrame
    segments: pd.DataFrame
    n_rows: int
    warnings: list[str] = field(default_factory=list)


def _line(i: int, kind: str) -> str:
    # CSV: header is line 1, so data row i sits on line i + 2; Parquet: rows count from 0.
    return f"line {i + 2}" if kind == "csv" else f"row {i}"


def read_trace(source: Path | str | pd.DataFrame) -> tuple[pd.DataFrame, str, str]:
    """Read and check a trace; returns (frame with ``ts`` UTC, ``speed_kmh``, altitude, optional columns,
    the name used in messages, ``csv``/``parquet``/``frame``).

    Raises ValueError naming the file, line and column of the first bad value.
    """
    if isinstance(source, pd.DataFrame):
        raw, name, kind = source.copy(), "<DataFrame>", "frame"
    else:
        path = Path(source)
        name = str(path)
        if not path.is_file():
            raise FileNotFoundError(f"trace {path}: no such file")
        kind = "parquet" if path.suffix.lower() in (".parquet", ".pq") else "csv"
        try:
            raw = pd.read_parquet(path) if kind == "parquet" else pd.read_csv(path, skipinitialspace=True)
        except Exception as exc:  # the readers raise many types; the user needs the file and the reason
            raise ValueError(f"trace {path}: cannot read as {kind.upper()} ({exc})") from None
    raw = raw.rename(
        columns={c: _ALIASES.get(str(c).strip().lower(), str(c).strip().lower()) for c in raw.columns}
    )
    alt_col = "alt_smooth_m" if "alt_smooth_m" in raw.columns else "altitude_m"
    missing = [c for c in ("time", "speed_kmh", alt_col) if c not in raw.columns]
    if missing:
        raise ValueError(
            f"trace {name}: missing column(s) {missing}; need time, speed_kmh and altitude_m (raw) or "
            f"alt_smooth_m (smoothed); optional ambient_c, hvac_on. Found {list(raw.columns)}"
        )
    if raw.empty:
        raise ValueError(f"trace {name}: no rows")
    out = pd.DataFrame(index=raw.index)
    out["ts"] = _times(raw["time"], name, kind)
    for col in ("speed_kmh", alt_col, "ambient_c"):
        if col not in raw.columns:
            continue
        values = pd.to_numeric(raw[col], errors="coerce")
        bad = values.isna() & raw[col].notna()
        if bad.any():
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise ValueError(f"trace {name}, {_line(i, kind)}: {col} {raw[col].iloc[i]!r} is not a number")
        out[col] = values.astype(float)
    speed = out["speed_kmh"]
    bad = speed.isna() | (speed < 0) | ~np.isfinite(speed.fillna(0))
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(
            f"trace {name}, {_line(i, kind)}: speed_kmh must be a finite number >= 0, got {speed.iloc[i]}"
        )
    if out[alt_col].isna().all():
        raise ValueError(f"trace {name}: {alt_col} has no value (climb and descent need altitude)")
    if "hvac_on" in raw.columns:
        out["hvac_on"] = _booleans(raw["hvac_on"], name, kind)
    dt = out["ts"].diff().dt.total_seconds().to_numpy()[1:]
    if (dt <= 0).any():
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise ValueError(f"trace {name}, {_line(i, kind)}: time does not increase ({out['ts'].iloc[i]})")
    return out.reset_index(drop=True), name, kind


def _times(col: pd.Series, name: str, kind: str) -> pd.Series:
    if pd.api.types.is_datetime64_any_dtype(col):
        ts = pd.to_datetime(col, utc=True)
    elif pd.api.types.is_numeric_dtype(col):
        ts = TRACE_EPOCH + pd.to_timedelta(col.astype(float), unit="s")
    else:
        ts = pd.to_datetime(col, utc=True, errors="coerce", format="ISO8601")
    bad = ts.isna()
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(
            f"trace {name}, {_line(i, kind)}: time {col.iloc[i]!r} is neither an ISO timestamp nor seconds"
        )
    return ts.dt.tz_convert("UTC").dt.as_unit("us")  # µs, like the lake; the steps below rely on it


def _booleans(col: pd.Series, name: str, kind: str) -> pd.Series:
    mapping = {
        "true": True,
        "false": False,
        "1": True,
        "0": False,
        "1.0": True,
        "0.0": False,
        "on": True,
        "off": False,
    }
    text = col.astype(str).str.strip().str.lower()
    out = text.map(mapping)
    bad = out.isna() & col.notna()
    if bad.any():
        i = int(np.flatnonzero(bad.to_numpy())[0])
        raise ValueError(f"trace {name}, {_line(i, kind)}: hvac_on {col.iloc[i]!r} is not true/false or 1/0")
    return out.astype("boolean")


def trace_telemetry(
    trace: pd.DataFrame, *, ambient_c: float | None = None, hvac_on: bool | None = None
) -> pa.Table:
    """Telemetry rows (the ``telemetry_1hz`` columns the warehouse SQL reads) for a checked trace.

    Built the way ingest builds a day (see ``pipelines/ingest/build.py``, TUM path): 1-second bins, then
    :func:`derive`. The battery is absent (power 0), so the rows' step energy is 0; the SQL still runs as
    on real data. ``ambient_c`` / ``hvac_on`` fill the columns the trace lacks.
    """
    smoothed = "alt_smooth_m" in trace.columns
    alt_col = "alt_smooth_m" if smoothed else "altitude_m"
    n = len(trace)
    hvac = trace["hvac_on"] if "hvac_on" in trace else pd.Series([hvac_on] * n, dtype="boolean")
    ambient = trace["ambient_c"] if "ambient_c" in trace else pd.Series([ambient_c] * n, dtype=float)
    frame = pl.DataFrame(
        {
            "ts_us": trace["ts"].astype("int64").to_numpy(),  # read_trace gives µs
            "speed_can_kmh": trace["speed_kmh"].to_numpy(float),
            "alt_m": trace[alt_col].to_numpy(float),
            "hvac_on": pl.Series([None if pd.isna(v) else bool(v) for v in hvac], dtype=pl.Boolean),
            "ambient_c": ambient.to_numpy(float),
        }
    ).with_columns(pl.col("alt_m").fill_nan(None), pl.col("ambient_c").fill_nan(None))
    df = resample(
        frame,
        {"speed_can_kmh": MEAN, "alt_m": MEAN, "hvac_on": ANY},
        [(frame.select("ts_us", "ambient_c"), {"ambient_c": last(60)})],
    )
    df = df.with_columns(
        pl.lit(0.0).alias("battery_voltage_v"),
        pl.lit(0.0).alias("battery_current_a"),
        pl.lit(0.0).alias("battery_power_kw"),
        pl.lit(None, dtype=pl.Float64).alias("lat"),
        pl.lit(None, dtype=pl.Float64).alias("lon"),
        pl.lit(False).alias("gps_fix"),
        pl.lit(None, dtype=pl.Int32).alias("source_trip"),
    )
    out = derive(df, cadence_s=1.0, has_can_speed=True)
    if smoothed:  # already smoothed along the whole drive: smoothing a slice again would change it
        out = out.with_columns(pl.col("alt_m").alias("alt_smooth_m"))
    out = out.with_columns(
        pl.lit(VEHICLE_ID).alias("vehicle_id"),
        pl.from_epoch("ts_us", time_unit="us").dt.replace_time_zone("UTC").alias("ts"),
        pl.lit(None, dtype=pl.Float64).alias("soc_pct"),
        pl.col("n_frames").cast(pl.Int32),
    )
    cols = [
        "vehicle_id", "ts", "source_trip", "speed_kmh", "step_distance_km", "step_energy_kwh",
        "battery_power_kw", "battery_current_a", "alt_smooth_m", "ambient_c", "hvac_on", "soc_pct", "charging", "gps_fix",
        "position_jump", "speed_spike", "is_lapse", "lapse_s", "n_frames", "speed_source",
    ]  # fmt: skip
    return out.select(cols).to_arrow()


def trace_regressors(
    source: Path | str | pd.DataFrame,
    *,
    ambient_c: float | None = None,
    hvac_on: bool | None = None,
    segment_minutes: Sequence[int] = SEGMENT_MINUTES,
    rules: TripRules = DEFAULT_RULES,
) -> TraceRegressors:
    """The trip and segment rows of a trace, computed by the warehouse SQL on it (in-memory DuckDB).

    The trace must hold exactly one trip by the pipeline's rule (``docs/warehouse.md``): a trace the rule
    cuts in two (a standstill of 15 min or more, a gap over 5 min) is refused, as is one with no trip.
    Nothing is written except a temporary Parquet file, removed before returning.
    """
    trace, name, kind = read_trace(source)
    warnings: list[str] = []
    for col, value, flag in (("ambient_c", ambient_c, "--ambient-c"), ("hvac_on", hvac_on, "--hvac-share")):
        if col in trace.columns and value is not None:
            warnings.append(f"trace {name} has a {col} column; {flag} {value} is ignored")
        if col not in trace.columns and value is None:
            raise ValueError(f"trace {name} has no {col} column; give {flag} (for the whole trace)")
    table = trace_telemetry(trace, ambient_c=ambient_c, hvac_on=hvac_on)
    steps = pd.Series(np.diff(trace["ts"].astype("int64").to_numpy()) / 1e6)
    long_steps = steps[steps > rules.lapse_s]
    if len(long_steps):
        i = int(long_steps.idxmax()) + 1
        warnings.append(
            f"trace {name}: {len(long_steps)} time step(s) longer than {rules.lapse_s:g} s (longest "
            f"{long_steps.max():g} s, ending at {_line(i, kind)}): lapses, counted as the pipeline counts them; the "
            f"models were fitted on 1 Hz data and a long step hides speed changes (kinetic terms too small)"
        )
    p = rules.params()
    ts = pd.DatetimeIndex(trace["ts"])
    # The trip rule keeps trips starting on the given local days; in UTC, every day the trace touches.
    days = [d.date() for d in pd.date_range(ts.min().floor("D"), ts.max().floor("D"), freq="D")]
    # One thread, as the warehouse's passes (single_threaded): the trips' and segments' plain sums add
    # their rows in time order only there, so a trace gets the bits its trip would in the warehouse.
    con = install_macros(duckdb.connect(":memory:", config={"threads": 1}))
    try:
        # First by the rule for continuous logs, to refuse a trace that holds no trip or several.
        trips = _trips(con, table, p, days)
        if len(trips) == 0:
            raise ValueError(
                f"trace {name}: no trip in it by the pipeline's rule (more than {p['min_distance_km']:g} km and "
                f"more than {p['min_moving_s']:g} s above {p['moving_kmh']:g} km/h)"
            )
        if len(trips) > 1:
            spans = "; ".join(f"{r.start_ts:%H:%M:%S}-{r.end_ts:%H:%M:%S}" for r in trips.itertuples())
            raise ValueError(
                f"trace {name}: the pipeline's trip rule cuts it into {len(trips)} trips ({spans} UTC): a "
                f"standstill of {p['standstill_s'] / 60:g} min or more, or a gap over {p['gap_s'] / 60:g} min, "
                f"ends a trip. Predict each trip from its own trace"
            )
        # Then as what it is: one trip cut by its user, like a publisher's trip (source_trip set), so it
        # spans the whole trace. A trace cut from the lake holds the trip's idle seconds, and the trace has
        # no battery to tell an on car from an off one.
        trips = _trips(
            con,
            table.set_column(
                table.schema.get_field_index("source_trip"),
                "source_trip",
                pa.array([1] * table.num_rows, pa.int32()),
            ),
            p,
            days,
        )
        con.execute("CREATE TABLE trips AS SELECT * FROM trips_staging")  # segments.sql reads `trips`
        run_sql(
            con,
            "segments",
            {"vehicle_id": VEHICLE_ID, "days": days, "segment_minutes": [int(m) for m in segment_minutes]},
        )
        segments = con.execute("SELECT * FROM segments_staging ORDER BY segment_minutes, segment_index").df()
    finally:
        con.close()
    return TraceRegressors(trip=trips, segments=segments, n_rows=table.num_rows, warnings=warnings)


def _trips(con: duckdb.DuckDBPyConnection, table: pa.Table, p: dict, days: list) -> pd.DataFrame:
    """``trips_staging`` of the telemetry rows ``table`` by the warehouse SQL, in ``con``."""
    with tempfile.TemporaryDirectory(prefix="ev-energy-trace-") as tmp:
        path = Path(tmp) / "part-0.parquet"
        pq.write_table(table, path)
        # Every rule parameter: run_sql binds the ones the statement uses, so a new threshold in the
        # pipeline's SQL reaches the trace path without an edit here.
        run_sql(con, "telemetry_steps", {**p, "files": [str(path)], "vehicle_id": VEHICLE_ID})
    run_sql(con, "trips", {**p, "vehicle_id": VEHICLE_ID, "timezone": "UTC", "days": days})
    return con.execute("SELECT * FROM trips_staging ORDER BY start_ts").df()
