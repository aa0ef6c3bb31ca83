"""The ``telemetry_1hz`` schema and its atomic Parquet storage: one object per shard-day.

``telemetry_1hz/date=<D>/shard=<S>/part.parquet`` holds every vehicle of shard S on local day D, sorted
by vehicle and time, one row group per vehicle; ``ingest_reports/date=<D>/shard=<S>/reports.json`` their
ingest reports, keyed by vehicle (``pipelines.layout``). A fleet of 10 000 cars in 16 shards writes
5 840 objects a year where one file per vehicle-day made 3.65 M.
"""

from __future__ import annotations

import contextlib
import functools
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pipelines.layout import LEGACY_PREFIX, SHARD_DAY_GLOB, LakeLayout
from pipelines.objectstore import ObjectPath
from pipelines.quality import quarantine
from pipelines.shards import shard_key, shard_of
from pipelines.storage import atomic_path, atomic_write_text, no_lock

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


def schema_metadata(source_files: list[str] | dict[str, list[str]] | None = None) -> dict[bytes, bytes]:
    """The ``ev_energy`` schema metadata: units, sign convention, source files, code version.

    ``source_files``: a vehicle-day table's files, or, on a shard-day object, vehicle -> its files.
    """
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
    """The shard-day object that holds ``vehicle_id``'s day (see :meth:`LakeLayout.partition`)."""
    return LakeLayout(lake_root).partition(vehicle_id, day)


def read_reports(lake_root: Path | ObjectPath, day: date, shard: str) -> dict[str, dict]:
    """The ingest reports of a shard-day, vehicle -> report (empty when none was written)."""
    path = LakeLayout(lake_root).shard_reports(day, shard)
    try:
        text = path.read_text()
    except FileNotFoundError:
        return {}
    try:
        reports = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"{path}: not a JSON object of ingest reports ({exc})") from None
    if not isinstance(reports, dict):
        raise ValueError(f"{path}: not a JSON object of ingest reports keyed by vehicle")
    return reports


# A vehicle's new rows: a table, a Parquet file holding them (staged, or an old layout's), or None (none).
VehicleRows = pa.Table | Path | ObjectPath | None


def _read_parquet(path: Path | ObjectPath) -> pa.Table:
    # Through ParquetFile, not read_table: a path with k=v folders would grow Hive columns.
    with path.open("rb") as handle:
        return pq.ParquetFile(handle).read()


def _sources(schema: pa.Schema) -> dict[str, list[str]] | list[str]:
    """The ``source_files`` of a table's or an object's ``ev_energy`` metadata."""
    raw = (schema.metadata or {}).get(b"ev_energy")
    return json.loads(raw).get("source_files", []) if raw else []


def _conformed(table: pa.Table) -> pa.Table:
    """``table`` with exactly the telemetry schema's columns (an ingest-1 file lacks quality_flags)."""
    cols = [
        table.column(f.name).cast(f.type) if f.name in table.column_names else pa.nulls(len(table), f.type)
        for f in TELEMETRY_SCHEMA
    ]
    out = pa.Table.from_arrays(cols, schema=TELEMETRY_SCHEMA.remove_metadata())
    if len(out) > 1 and not pc.all(pc.greater(out["ts"][1:], out["ts"][:-1])).as_py():
        out = out.sort_by("ts")
    return out


def _given(table: pa.Table) -> pa.Table:
    return table


def _row_group_vehicles(pf: pq.ParquetFile) -> list[str | None]:
    """Per row group, the one vehicle its statistics say it holds (None: several, or no statistics)."""
    col = pf.schema_arrow.get_field_index("vehicle_id")
    out: list[str | None] = []
    for i in range(pf.metadata.num_row_groups):
        stats = pf.metadata.row_group(i).column(col).statistics
        one = stats is not None and stats.has_min_max and stats.min == stats.max and stats.null_count == 0
        out.append(stats.min if one else None)
    return out


def vehicle_rows(path: Path | ObjectPath, vehicle_id: str) -> pa.Table:
    """One vehicle's rows of a shard-day object, reading only its row groups (none: no rows)."""
    with path.open("rb") as handle:
        pf = pq.ParquetFile(handle)
        groups = [i for i, v in enumerate(_row_group_vehicles(pf)) if v in (vehicle_id, None)]
        table = pf.read_row_groups(groups) if groups else pf.schema_arrow.empty_table()
    return table.filter(pc.equal(table["vehicle_id"], vehicle_id))


def lake_vehicle_days(lake_root: Path | ObjectPath) -> dict[str, list[date]]:
    """vehicle -> the days the lake holds rows of it for, sorted (from the objects' footers only)."""
    out: dict[str, set[date]] = {}
    for path in LakeLayout(lake_root).telemetry_root.glob(SHARD_DAY_GLOB):
        day = date.fromisoformat(path.parent.parent.name.removeprefix("date="))
        with path.open("rb") as handle:
            pf = pq.ParquetFile(handle)
            vehicles = _row_group_vehicles(pf)
            if None in vehicles:
                vehicles = pc.unique(pf.read(columns=["vehicle_id"])["vehicle_id"]).to_pylist()
        for v in vehicles:
            out.setdefault(v, set()).add(day)
    return {v: sorted(d) for v, d in sorted(out.items())}


def write_shard_day(
    lake_root: Path | ObjectPath,
    day: date,
    shard: str,
    tables: Mapping[str, VehicleRows],
    reports: Mapping[str, dict],
) -> Path | ObjectPath:
    """Replace the rows of the vehicles in ``tables`` in the shard-day object, keep every other
    vehicle's, and do the same with their ingest reports; returns the object's path.

    The object is written whole and atomically (a temporary file renamed over it, or one PUT), rows
    sorted by vehicle and time, one row group per vehicle: a reader of one vehicle reads only its
    row group (DuckDB and pyarrow skip the others by their statistics). A vehicle whose new rows are
    None (or empty) leaves the object; an object left without rows is removed. Vehicles are streamed
    one at a time, so memory holds one vehicle-day, not the shard-day. The caller serialises writers
    of one shard-day (:class:`ShardDayWriter` takes a lock): this is a read-replace-write.
    """
    layout = LakeLayout(lake_root)
    path = layout.shard_day(day, shard)
    loaders: dict[str, list[Callable[[], pa.Table]]] = {}
    sources: dict[str, list[str]] = {}
    with contextlib.ExitStack() as stack:
        if path.exists():
            old = pq.ParquetFile(stack.enter_context(path.open("rb")))
            old_sources = _sources(old.schema_arrow)
            for i, vehicle in enumerate(_row_group_vehicles(old)):
                if vehicle is not None:
                    if vehicle not in tables:
                        loaders.setdefault(vehicle, []).append(functools.partial(old.read_row_group, i))
                    continue
                group = old.read_row_group(i)  # several vehicles in one group: split it here
                for v in pc.unique(group["vehicle_id"]).to_pylist():
                    if v not in tables:
                        rows = group.filter(pc.equal(group["vehicle_id"], v))
                        loaders.setdefault(v, []).append(functools.partial(_given, rows))
            if isinstance(old_sources, dict):
                sources.update({v: f for v, f in old_sources.items() if v in loaders})
        for vehicle_id, rows in tables.items():
            if rows is None:
                continue
            if isinstance(rows, pa.Table):
                if rows.num_rows == 0:
                    continue
                if not rows.schema.equals(TELEMETRY_SCHEMA, check_metadata=False):
                    raise ValueError(f"{vehicle_id} {day}: table does not have the telemetry_1hz schema")
                sources[vehicle_id] = list(_sources(rows.schema))
                loaders[vehicle_id] = [functools.partial(_given, rows)]
            else:
                with rows.open("rb") as handle:  # a local Path or an object: both open for reading
                    sources[vehicle_id] = list(_sources(pq.ParquetFile(handle).schema_arrow))
                loaders[vehicle_id] = [functools.partial(_read_parquet, rows)]
        if not loaders:
            path.unlink(missing_ok=True)
        else:
            schema = TELEMETRY_SCHEMA.with_metadata(schema_metadata(dict(sorted(sources.items()))))
            with atomic_path(path) as tmp, pq.ParquetWriter(tmp, schema, compression="zstd") as writer:
                for vehicle_id in sorted(loaders):
                    table = pa.concat_tables([_conformed(load()) for load in loaders[vehicle_id]])
                    if table.num_rows == 0:
                        continue
                    if not pc.all(pc.equal(table["vehicle_id"], vehicle_id)).as_py():
                        raise ValueError(f"{path}: the rows given as {vehicle_id}'s name another vehicle")
                    writer.write_table(table, row_group_size=table.num_rows)
    merged = {**read_reports(lake_root, day, shard), **reports}
    text = json.dumps(dict(sorted(merged.items())), indent=2, sort_keys=True, default=str)
    atomic_write_text(layout.shard_reports(day, shard), text)
    return path


def write_partition(
    lake_root: Path | ObjectPath, vehicle_id: str, day: date, table: pa.Table, report: dict
) -> Path | ObjectPath:
    """Replace one vehicle-day in its shard-day object (the other vehicles' rows stay) and its ingest
    report; an empty table removes its rows. Returns the object's path. (The telemetry stage writes
    through :class:`ShardDayWriter`, one write per shard-day.)"""
    shard = shard_key(shard_of(vehicle_id))
    return write_shard_day(lake_root, day, shard, {vehicle_id: table}, {vehicle_id: report})


def staged_folder(staging: Path, day: date, shard: str) -> Path:
    """The staging folder of one shard-day (:class:`ShardDayWriter`)."""
    return Path(staging) / day.isoformat() / shard


def _vehicle_staged_folder(staging: Path, vehicle_id: str, day: date) -> Path:
    """The staging folder of the shard-day a vehicle-day belongs to."""
    return staged_folder(staging, day, shard_key(shard_of(vehicle_id)))


def stage_vehicle_day(staging: Path, vehicle_id: str, day: date, table: pa.Table, report: dict) -> None:
    """Write one built vehicle-day and its report to the staging folder ``staging`` of a
    :class:`ShardDayWriter` (an empty table: the vehicle has no rows that day). A worker process
    that built the day stages it, so its rows never travel to the writer's process."""
    if table.num_rows and not table.schema.equals(TELEMETRY_SCHEMA, check_metadata=False):
        raise ValueError(f"{vehicle_id} {day}: table does not have the telemetry_1hz schema")
    folder = _vehicle_staged_folder(staging, vehicle_id, day)
    folder.mkdir(parents=True, exist_ok=True)
    staged = folder / f"{vehicle_id}.parquet"
    if table.num_rows:
        # Local and read back once: lz4 is cheaper than the lake's zstd and the values are the same.
        pq.write_table(table, staged, compression="lz4")
    else:
        staged.unlink(missing_ok=True)
    (folder / f"{vehicle_id}.json").write_text(json.dumps(report, default=str))


def staged_table(staging: Path, vehicle_id: str, day: date) -> pa.Table:
    """A vehicle-day :func:`stage_vehicle_day` staged, as it was built (no rows: an empty table)."""
    staged = _vehicle_staged_folder(staging, vehicle_id, day) / f"{vehicle_id}.parquet"
    return _read_parquet(staged) if staged.exists() else empty_table()


class ShardDayWriter:
    """The lake writes of one telemetry stage: each vehicle-day is staged on local disk as it is
    built, and :meth:`flush` writes every shard-day object the stage touched once.

    Staging keeps memory bounded by one vehicle-day however many vehicles and days a run has, and
    lets the per-vehicle-day builds run in any order. ``lock``: shard -> a context manager held
    around each shard-day's read-replace-write, so two runs of one shard cannot lose each other's
    vehicles.
    """

    def __init__(
        self,
        lake_root: Path | ObjectPath,
        staging: Path,
        lock: Callable[[str], contextlib.AbstractContextManager[None]] = no_lock,
    ) -> None:
        self.lake_root, self.staging, self.lock = lake_root, Path(staging), lock
        self.pending: dict[tuple[date, str], set[str]] = {}

    def add(self, vehicle_id: str, day: date, table: pa.Table, report: dict) -> None:
        """Stage one built vehicle-day (an empty table: the vehicle has no rows that day)."""
        stage_vehicle_day(self.staging, vehicle_id, day, table, report)
        self.staged(vehicle_id, day)

    def staged(self, vehicle_id: str, day: date) -> None:
        """Count in a vehicle-day staged already (:func:`stage_vehicle_day`, by a worker process)."""
        self.pending.setdefault((day, shard_key(shard_of(vehicle_id))), set()).add(vehicle_id)

    def flush(self) -> list[Path | ObjectPath]:
        """Write every staged shard-day into its object (replacing only the staged vehicles' rows and
        reports), in date order; returns the objects written.

        The staged days stay where they are: the stage's validation may still be reading them while
        this writes, and the stage removes its staging folder at its end.
        """
        written = []
        for (day, shard), vehicles in sorted(self.pending.items()):
            folder = staged_folder(self.staging, day, shard)
            tables: dict[str, VehicleRows] = {}
            reports: dict[str, dict] = {}
            for vehicle_id in sorted(vehicles):
                staged = folder / f"{vehicle_id}.parquet"
                tables[vehicle_id] = staged if staged.exists() else None
                reports[vehicle_id] = json.loads((folder / f"{vehicle_id}.json").read_text())
            with self.lock(shard):
                written.append(write_shard_day(self.lake_root, day, shard, tables, reports))
        self.pending.clear()
        return written


@dataclass
class Migration:
    """What :func:`migrate_lake` did: old vehicle-day files moved, shard-day objects written."""

    files: int = 0
    reports: int = 0
    objects: list[Path | ObjectPath] = field(default_factory=list)
    quarantine_rows: int = 0  # rows of the old lake-wide quarantine moved into its shards' objects


def migrate_lake(
    lake_root: Path | ObjectPath,
    lock: Callable[[str], contextlib.AbstractContextManager[None]] = no_lock,
) -> Migration:
    """Move an old-layout lake (``vehicle=<id>/date=<D>/part-0.parquet`` and its ``report.json``) into
    shard-day objects, and the old lake-wide quarantine into one object per shard; one-off and idempotent.

    Each shard-day object is written atomically with its vehicles' rows (replacing those vehicles'
    rows if a newer object already holds them, keeping the others), then its reports; only then are
    that shard-day's old files removed (``lock``: shard -> held around each object's write, as the
    telemetry stage does). A crash at any point leaves every vehicle-day readable in the
    old file or the new object, and a rerun finishes the job (it finds only what is left).
    """
    layout = LakeLayout(lake_root)
    by_shard_day: dict[tuple[date, str], dict[str, list[Path | ObjectPath]]] = {}

    def _add(vehicle_id: str, day_folder: str, path: Path | ObjectPath) -> None:
        day = date.fromisoformat(day_folder.removeprefix("date="))
        key = (day, shard_key(shard_of(vehicle_id)))
        by_shard_day.setdefault(key, {}).setdefault(vehicle_id, []).append(path)

    for path in layout.legacy_telemetry():
        _add(path.parent.parent.name.removeprefix(LEGACY_PREFIX), path.parent.name, path)
    reports_root = layout.root / "ingest_reports"
    for path in sorted(reports_root.glob(f"{LEGACY_PREFIX}*/date=*/report.json")):
        _add(path.parent.parent.name.removeprefix(LEGACY_PREFIX), path.parent.name, path)
    done = Migration()
    for (day, shard), by_vehicle in sorted(by_shard_day.items()):
        tables: dict[str, VehicleRows] = {}
        reports: dict[str, dict] = {}
        for vehicle_id, paths in sorted(by_vehicle.items()):
            parquet = [p for p in paths if p.suffix == ".parquet"]
            if len(parquet) > 1:
                raise ValueError(f"{parquet[0].parent}: several Parquet files, expected part-0.parquet")
            tables[vehicle_id] = parquet[0] if parquet else None
            report = layout.legacy_report(vehicle_id, day)
            if report.exists():
                try:
                    reports[vehicle_id] = json.loads(report.read_text())
                except ValueError as exc:
                    raise ValueError(f"{report}: not a JSON ingest report ({exc})") from None
        with lock(shard):
            done.objects.append(write_shard_day(lake_root, day, shard, tables, reports))
        for paths in by_vehicle.values():
            for path in paths:
                path.unlink(missing_ok=True)
                done.files += path.suffix == ".parquet"
                done.reports += path.suffix == ".json"
                _remove_empty_parents(path, stop=layout.root)
    done.quarantine_rows = quarantine.split_legacy(lake_root, lock)
    return done


def _remove_empty_parents(path: Path | ObjectPath, stop: Path | ObjectPath) -> None:
    # An object store has no folders to leave behind; a local one keeps none of the old layout.
    if not isinstance(path, Path):
        return
    folder = path.parent
    while folder != stop and folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()
        folder = folder.parent
