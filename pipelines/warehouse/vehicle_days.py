"""The ``vehicle_days`` table: the per-vehicle-day state the shard-day partitions do not carry.

Written by the ingest stage through the warehouse writer (the build database, under its lock; the
next publish carries it to analysts), read back by the telemetry checks and the freshness check.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from datetime import date
from pathlib import Path

import duckdb
import pyarrow as pa

from .runner import run_sql, transaction
from .store import Warehouse

__all__ = [
    "VehicleDayRow",
    "Warehouse",
    "last_day_not_ok",
    "latest_vehicle_days",
    "read_run_vehicle_days",
    "write_vehicle_days",
]


@dataclass(frozen=True)
class VehicleDayRow:
    """One row of ``vehicle_days`` (``recorded_at`` is stamped on write)."""

    vehicle_id: str
    date: date
    shard: str
    status: str
    reason: str | None
    rows: int
    files: int
    files_fingerprint: str | None
    run_id: str
    code_version: str


_SCHEMA = pa.schema(
    [
        ("vehicle_id", pa.string()),
        ("date", pa.date32()),
        ("shard", pa.string()),
        ("status", pa.string()),
        ("reason", pa.string()),
        ("rows", pa.int64()),
        ("files", pa.int32()),
        ("files_fingerprint", pa.string()),
        ("run_id", pa.string()),
        ("code_version", pa.string()),
    ]
)


def write_vehicle_days(warehouse: Warehouse, rows: list[VehicleDayRow]) -> int:
    """Replace the rows of these vehicle-days in one transaction; the number written."""
    if not rows:
        return 0
    staging = pa.Table.from_pylist([asdict(r) for r in rows], schema=_SCHEMA)
    with warehouse.connect() as con:
        con.register("vehicle_days_staging", staging)
        try:
            with transaction(con):
                run_sql(con, "vehicle_days_write")
        finally:
            con.unregister("vehicle_days_staging")
    return len(rows)


def _rows(result: duckdb.DuckDBPyConnection) -> list[VehicleDayRow]:
    names = [f.name for f in fields(VehicleDayRow)]
    return [VehicleDayRow(**dict(zip(names, r, strict=True))) for r in result.fetchall()]


def read_run_vehicle_days(warehouse: Warehouse, run_id: str) -> list[VehicleDayRow]:
    """The rows one run wrote, from the build database."""
    with warehouse.connect() as con:
        return _rows(run_sql(con, "vehicle_days_of_run", {"run_id": run_id}))


def latest_vehicle_days(published: Path) -> dict[str, dict]:
    """Per vehicle, its newest ok day and newest processed day with that day's status, from the
    published warehouse (read-only: a check never holds the pipeline's file); empty before any run."""
    if not Path(published).is_file():
        return {}
    with duckdb.connect(str(published), read_only=True) as con:
        exists = run_sql(con, "table_exists", {"name": "vehicle_days"}).fetchone()[0]
        if not exists:
            return {}
        cur = run_sql(con, "vehicle_days_latest")
        names = [d[0] for d in cur.description]
        return {r[0]: dict(zip(names[1:], r[1:], strict=True)) for r in cur.fetchall()}


def last_day_not_ok(latest: dict[str, dict]) -> dict[str, str]:
    """vehicle -> "<day>: <status> (<reason>)" for the vehicles whose latest processed day is not ok."""
    return {
        v: f"{d['last_day']}: {d['last_status']}" + (f" ({d['last_reason']})" if d["last_reason"] else "")
        for v, d in latest.items()
        if d["last_status"] != "ok"
    }
