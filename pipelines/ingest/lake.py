"""The ``telemetry_1hz`` schema and its atomic Hive-partitioned Parquet storage."""

from __future__ import annotations

import json
from datetime import date
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from pipelines.layout import LakeLayout
from pipelines.objectstore import ObjectPath
from pipelines.storage import atomic_path, atomic_write_text

INGEST_VERSION = "ingest-2"

UNITS: dict[str, str] = {
    "ts": "UTC, start of the 1-second bin",
    "battery_voltage_v": "V",
    "battery_current_a": "A, + = discharge",
    "battery_power_kw": "kW, mean of per-sample V*I, + = discharge",
    "soc_pct": "%",
    "gids": "GID (~80 Wh)",
    "ambient_c": "degC",
    "heater_power_w": "W",
    "charge_limit_kw": "kW",
    "discharge_limit_kw": "kW",
    "speed_can_kmh": "km/h",
    "speed_gps_kmh": "km/h",
    "speed_kmh": "km/h",
    "lat": "deg WGS84",
    "lon": "deg WGS84",
    "alt_m": "m above MSL",
    "alt_smooth_m": "m",
    "step_distance_km": "km",
    "accel_mps2": "m/s^2",
    "step_energy_kwh": "kWh, + = drawn from the battery",
    "lapse_s": "s",
    "quality_flags": "bitmask of pipelines.ingest.quality.FLAG_BITS (0 = clean)",
}

_FIELDS: list[tuple[str, pa.DataType]] = [
    ("vehicle_id", pa.string()),
    ("ts", pa.timestamp("us", tz="UTC")),
    ("source", pa.string()),
    ("source_trip", pa.int32()),
    ("battery_voltage_v", pa.float64()),
    ("battery_current_a", pa.float64()),
    ("battery_power_kw", pa.float64()),
    ("soc_pct", pa.float64()),
    ("gids", pa.float64()),
    ("ambient_c", pa.float64()),
    ("hvac_on", pa.bool_()),
    ("heater_power_w", pa.float64()),
    ("charge_limit_kw", pa.float64()),
    ("discharge_limit_kw", pa.float64()),
    ("speed_can_kmh", pa.float64()),
    ("speed_gps_kmh", pa.float64()),
    ("speed_kmh", pa.float64()),
    ("speed_source", pa.string()),
    ("lat", pa.float64()),
    ("lon", pa.float64()),
    ("alt_m", pa.float64()),
    ("alt_smooth_m", pa.float64()),
    ("step_distance_km", pa.float64()),
    ("accel_mps2", pa.float64()),
    ("step_energy_kwh", pa.float64()),
    ("n_frames", pa.int32()),
    ("lapse_s", pa.float64()),
    ("is_lapse", pa.bool_()),
    ("gps_fix", pa.bool_()),
    ("position_jump", pa.bool_()),
    ("speed_spike", pa.bool_()),
    ("charging", pa.bool_()),
    # Last, and new in ingest-2: partitions written before it lack the column (read with union_by_name).
    ("quality_flags", pa.int32()),
]


def schema_metadata(source_files: list[str] | None = None) -> dict[bytes, bytes]:
    """The ``ev_energy`` schema metadata: units, sign convention, source files, code version."""
    meta = {
        "units": UNITS,
        "sign_convention": {
            "battery_current_a": "+ = discharge",
            "battery_power_kw": "+ = discharge",
            "step_energy_kwh": "+ = drawn from the battery",
        },
        "source_files": source_files or [],
        "code_version": INGEST_VERSION,
    }
    return {b"ev_energy": json.dumps(meta, sort_keys=True).encode()}


TELEMETRY_SCHEMA: pa.Schema = pa.schema([pa.field(n, t) for n, t in _FIELDS], metadata=schema_metadata())


def empty_table() -> pa.Table:
    """A table with the telemetry schema and no rows."""
    return TELEMETRY_SCHEMA.empty_table()


def to_table(df: pl.DataFrame, source_files: list[str]) -> pa.Table:
    """Cast a derived frame (``ts_us`` int µs or ``ts``) to exactly :data:`TELEMETRY_SCHEMA`."""
    if "ts" not in df.columns:
        df = df.with_columns(pl.col("ts_us").cast(pl.Datetime("us", "UTC")).alias("ts"))
    cols = []
    for name, typ in _FIELDS:
        if name in df.columns:
            arr = df[name].to_arrow()
            if isinstance(arr, pa.ChunkedArray):
                arr = arr.combine_chunks()
            if arr.type != typ:
                arr = arr.cast(pa.large_string() if pa.types.is_string(typ) else typ).cast(typ)
        else:
            arr = pa.nulls(df.height, typ)
        cols.append(arr)
    schema = TELEMETRY_SCHEMA.with_metadata(schema_metadata(source_files))
    return pa.Table.from_arrays(cols, schema=schema)


def partition_path(lake_root: Path | ObjectPath, vehicle_id: str, day: date) -> Path | ObjectPath:
    """``lake_root/telemetry_1hz/vehicle=<id>/date=<D>/part-0.parquet`` (see :class:`LakeLayout`)."""
    return LakeLayout(lake_root).partition(vehicle_id, day)


def report_path(lake_root: Path | ObjectPath, vehicle_id: str, day: date) -> Path | ObjectPath:
    """``lake_root/ingest_reports/vehicle=<id>/date=<D>/report.json`` (see :class:`LakeLayout`)."""
    return LakeLayout(lake_root).report(vehicle_id, day)


def write_partition(
    lake_root: Path | ObjectPath, vehicle_id: str, day: date, table: pa.Table, report: dict
) -> Path | ObjectPath:
    """Atomically write (replace) one vehicle-day partition and its ingest report.

    The Parquet file goes to a temporary file in the same folder and is renamed over the old one,
    so a crash leaves the previous version or nothing. An empty table removes the partition file
    (no rows, no file); the report is written either way. Returns the partition file's path.
    """
    path = partition_path(lake_root, vehicle_id, day)
    if table.num_rows == 0:
        path.unlink(missing_ok=True)
    else:
        if not table.schema.equals(TELEMETRY_SCHEMA, check_metadata=False):
            raise ValueError("table does not have the telemetry_1hz schema")
        with atomic_path(path) as tmp:
            pq.write_table(table, tmp, compression="zstd")
    text = json.dumps(report, indent=2, sort_keys=True, default=str)
    atomic_write_text(report_path(lake_root, vehicle_id, day), text)
    return path
