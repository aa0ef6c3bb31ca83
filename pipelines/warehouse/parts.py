"""Trips and segments computed in worker processes into Parquet parts, then loaded by the one writer.

DuckDB lets one process write the build database, so the SQL that cuts trips and segments used to run
on that one connection, one core, while the other idled. A pass (one vehicle, a batch of
:data:`~pipelines.warehouse.build.BATCH_DAYS` days) needs nothing from the database: it reads its
telemetry from the lake, detects the trips, cuts their segments, and is the same to the bit wherever
it runs (:func:`~pipelines.warehouse.build.stage_pass` on one DuckDB thread). So each pass runs in a
worker of the shared pool (:mod:`pipelines.workers`) on its own in-memory DuckDB (no lock on the build
database, ``EV_ENERGY_DUCKDB_MEMORY`` each) and writes both tables' rows as Parquet parts, each
atomically:

```
HOME/.build/warehouse-parts/run-<run_id>/<vehicle_id>/<first day>_<last day>_<digest>.trips.parquet
                                                                              .segments.parquet
```

By vehicle and batch, not by shard-day: a pass is the unit of compute and of replacement (the loader
deletes exactly its vehicle-days and inserts its part in one transaction), so each part has one
writer and is never merged; a shard-day file would gather the passes of many vehicles and need the
lake's read-replace-write under a lock, for files that live only until the load. The digest covers the
pass's days and rules, so a part is only ever loaded by a pass that asks for exactly those rows.

Parts belong to one run (the folder is named by its run id): the ``trips`` step clears its run's folder
before computing (a retried step replaces its parts), the ``segments`` step removes it once its
parts are loaded, and a failed run's folder is never read by another run; the ``trips`` step removes
such folders once they are :data:`STALE_AFTER_S` old. Without a run id the parts go to a private folder
removed at the end of the stage.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import date
from pathlib import Path

import duckdb

from pipelines.layout import HomeLayout
from pipelines.objectstore import ObjectPath, register
from pipelines.storage import atomic_path, clean_staging, staging_dir
from pipelines.workers import in_order, worker_pool

from .build import BATCH_DAYS, day_batches, stage_pass, write_staged
from .rules import DEFAULT_RULES, SEGMENT_MINUTES, TripRules
from .runner import install_macros, run_sql
from .store import create_tables

__all__ = [
    "TABLES",
    "Pass",
    "RunParts",
    "compute_pass",
    "computed_passes",
    "load_part",
    "plan_passes",
    "remove_stale_parts",
    "run_parts",
]

TABLES = ("trips", "segments")
AHEAD_PER_WORKER = 2  # passes queued per worker beyond the one it runs: the loader never waits on a submit
STALE_AFTER_S = 24 * 3600.0  # a run folder untouched this long belongs to a run that failed or was killed
RUN_PREFIX = "run-"


@dataclass(frozen=True)
class Pass:
    """One SQL pass: a vehicle's batch of local days, in its time zone."""

    vehicle_id: str
    days: tuple[date, ...]
    timezone: str

    def name(self, rules: TripRules) -> str:
        """``<first>_<last>_<digest>``: the digest covers every day and rule, so a part names its rows."""
        spec = repr(
            (self.vehicle_id, self.timezone, self.days, sorted(rules.params().items()), SEGMENT_MINUTES)
        )
        digest = hashlib.sha256(spec.encode()).hexdigest()[:12]
        return f"{self.days[0].isoformat()}_{self.days[-1].isoformat()}_{digest}"


def plan_passes(
    days_by_vehicle: Mapping[str, Sequence[date]],
    timezones: Mapping[str, str],
    batch_days: int = BATCH_DAYS,
) -> list[Pass]:
    """The passes of a stage: each vehicle's days in batches of ``batch_days``, vehicles in order."""
    return [
        Pass(vehicle_id, tuple(batch), timezones[vehicle_id])
        for vehicle_id, days in days_by_vehicle.items()
        for batch in day_batches(days, batch_days)
    ]


@dataclass(frozen=True)
class RunParts:
    """The parts folder of one run (or of one stage, without a run id)."""

    root: Path

    def path(self, p: Pass, table: str, rules: TripRules = DEFAULT_RULES) -> Path:
        """The part of ``table`` (trips or segments) that pass ``p`` writes."""
        return self.root / p.vehicle_id / f"{p.name(rules)}.{table}.parquet"

    def clear(self) -> None:
        """Remove the folder and every part in it."""
        shutil.rmtree(self.root, ignore_errors=True)


def run_parts(layout: HomeLayout, run_id: str | None) -> RunParts:
    """The parts folder of run ``run_id``; None: a new private folder (``<pid>.<random>``)."""
    if run_id is None:
        return RunParts(staging_dir(layout.warehouse_parts))
    if not run_id or "/" in run_id or run_id.startswith("."):
        raise ValueError(f"run id {run_id!r} cannot name a folder of {layout.warehouse_parts}")
    return RunParts(layout.warehouse_parts / f"{RUN_PREFIX}{run_id}")


def remove_stale_parts(layout: HomeLayout, keep: RunParts, older_than_s: float = STALE_AFTER_S) -> list[Path]:
    """Remove the parts of runs that can no longer load them; returns the folders removed.

    A private folder goes when its process is gone; a run's folder once nothing in it changed for
    ``older_than_s`` (its run failed or was killed: no other run ever reads it, it only costs disk).
    """
    removed = clean_staging(layout.warehouse_parts)
    now = time.time()
    with contextlib.suppress(FileNotFoundError):
        for entry in os.scandir(layout.warehouse_parts):
            path = Path(entry.path)
            if not entry.name.startswith(RUN_PREFIX) or path == keep.root:
                continue
            newest = max((p.stat().st_mtime for p in path.rglob("*")), default=entry.stat().st_mtime)
            if now - newest > older_than_s:
                shutil.rmtree(path, ignore_errors=True)
                removed.append(path)
    return removed


def compute_pass(
    lake_root: Path | ObjectPath,
    p: Pass,
    parts: RunParts,
    rules: TripRules,
    memory_limit: str,
    temp_dir: Path,
) -> dict[str, int]:
    """Compute pass ``p`` on a private in-memory DuckDB and write its trips and segments parts; rows per table.

    What a worker runs. ``memory_limit``: DuckDB's limit for this connection (``EV_ENERGY_DUCKDB_MEMORY``);
    beyond it DuckDB spills under ``temp_dir``, in a folder of this process's own.
    """
    spill = temp_dir / f"worker-{os.getpid()}"
    # DuckDB creates only the last folder of its temp_directory, and only when it first spills: a
    # worker that spills before the build database ever has would fail on the missing parent.
    spill.mkdir(parents=True, exist_ok=True)
    # One thread: the pass's sums need it (single_threaded), and the pool already fills the cores.
    config = {"memory_limit": memory_limit, "temp_directory": str(spill), "threads": 1}
    con = duckdb.connect(":memory:", config=config)
    try:
        # A worker writes to the run's terminal, not Dagster's captured log: no progress bar there.
        con.execute("SET enable_progress_bar = false")
        create_tables(con, TABLES)  # the tables' types, for a pass without telemetry (no rows, typed parts)
        install_macros(con)
        register(con, lake_root)
        stage_pass(con, lake_root, p.vehicle_id, list(p.days), p.timezone, rules)
        rows = {}
        for table in TABLES:
            # Counted first, fetched to the end: the relation API refuses to start beside an unfinished result.
            rows[table] = int(con.execute(f"SELECT count(*) FROM {table}_staging").fetchall()[0][0])
            with atomic_path(parts.path(p, table, rules)) as tmp:
                con.table(f"{table}_staging").to_parquet(str(tmp))
        return rows
    finally:
        con.close()
        with contextlib.suppress(OSError):
            spill.rmdir()  # DuckDB removes its spill files on close; the folder stays when not empty


def computed_passes(
    lake_root: Path | ObjectPath,
    plan: Sequence[Pass],
    parts: RunParts,
    rules: TripRules,
    memory_limit: str,
    temp_dir: Path,
    workers: int,
) -> Iterator[tuple[Pass, dict[str, int]]]:
    """Compute the passes of ``plan`` into ``parts`` on ``workers`` processes (1: here); each pass with its
    row counts, in plan order, as soon as it and the ones before it are written."""
    tasks = [(compute_pass, (lake_root, p, parts, rules, memory_limit, temp_dir)) for p in plan]
    with worker_pool(workers, len(tasks)) as pool:
        yield from zip(plan, in_order(pool, tasks, AHEAD_PER_WORKER * workers), strict=True)


def load_part(
    con: duckdb.DuckDBPyConnection, parts: RunParts, p: Pass, table: str, rules: TripRules = DEFAULT_RULES
) -> int:
    """Replace ``table``'s rows of pass ``p``'s vehicle-days with its part, in one transaction; rows written."""
    path = parts.path(p, table, rules)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: the {table} part of {p.vehicle_id} {p.days[0]}..{p.days[-1]} is missing"
        )
    run_sql(con, f"{table}_staging_from_part", {"path": str(path)})
    return write_staged(con, table, p.vehicle_id, list(p.days))
