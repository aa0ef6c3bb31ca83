"""Build the trips and segments of vehicle-days from the telemetry_1hz lake (SQL in ``sql/``).

Each call reads the Parquet partitions it needs once (the requested days plus their neighbours, see
:func:`pipelines.warehouse.lake.context_days`), computes the rows in temporary tables, then deletes
the requested vehicle-days and inserts the new rows in one transaction, so a rerun never duplicates
and a reader of the database never sees half a day. The ``*_range`` variants do many days, one SQL
pass per batch of :data:`BATCH_DAYS` (what the assets run, through :mod:`pipelines.warehouse.stage`);
the single-day functions are the same code with one day. A day's rows are the same to the bit
whichever days shared its pass.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from datetime import date
from pathlib import Path

import duckdb

from pipelines.dem import stage_dem_ends
from pipelines.settings import dem_path

from .lake import context_days, telemetry_files
from .rules import DEFAULT_RULES, SEGMENT_MINUTES, TripRules
from .runner import run_sql, single_threaded, transaction

__all__ = [
    "build_segments",
    "build_segments_range",
    "build_trips",
    "build_trips_range",
    "day_batches",
    "load_telemetry_steps",
]


# Days per SQL pass. A pass holds its steps in one temp table and sorts them in windows, about 8 MiB
# per day of 1 Hz telemetry (72 days in one pass: 600 MiB; the two-year trips step peaked at 5.3 GiB),
# so a range is built in batches, each reading its own neighbouring days as a single day does:
# memory is flat in the days (72 days: 230 MiB in batches of 16, 170 MiB in batches of 8).
BATCH_DAYS = 16


def _days(days: Iterable[date]) -> list[date]:
    out = sorted(set(days))
    if not out:
        raise ValueError("no days given")
    return out


def day_batches(days: Iterable[date], size: int = BATCH_DAYS) -> Iterator[list[date]]:
    """``days`` sorted and cut into consecutive batches of at most ``size`` days."""
    ordered = _days(days)
    for i in range(0, len(ordered), size):
        yield ordered[i : i + size]


def load_telemetry_steps(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: Sequence[date],
    rules: TripRules = DEFAULT_RULES,
) -> int:
    """Fill the temp table ``telemetry_steps`` with the telemetry the trips of ``days`` need.

    Returns the number of rows read (0 when no partition exists or all are quarantined; the table
    is then absent).
    """
    con.execute("DROP TABLE IF EXISTS temp.telemetry_steps")
    files = telemetry_files(lake_root, vehicle_id, context_days(days))
    if not files:
        return 0
    p = rules.params()
    run_sql(
        con,
        "telemetry_steps",
        # Every rule parameter: run_sql binds the ones the statement uses.
        {**p, "files": files, "vehicle_id": vehicle_id},
    )
    row = con.execute("SELECT count(*) FROM telemetry_steps").fetchone()
    return int(row[0]) if row else 0


def _detect_trips(
    con: duckdb.DuckDBPyConnection, vehicle_id: str, days: list[date], timezone: str, rules: TripRules
) -> None:
    p = rules.params()
    run_sql(
        con,
        "trips",
        {**p, "vehicle_id": vehicle_id, "timezone": timezone, "days": days},
    )


def _empty_staging(con: duckdb.DuckDBPyConnection, table: str, like: str) -> None:
    # Same columns as the target, no rows: the write step then only deletes (a day whose
    # telemetry vanished or was quarantined loses its rows).
    con.execute(f"CREATE OR REPLACE TEMP TABLE {table} AS SELECT * FROM main.{like} LIMIT 0")


def _write(con: duckdb.DuckDBPyConnection, name: str, staging: str, vehicle_id: str, days: list[date]) -> int:
    row = con.execute(f"SELECT count(*) FROM {staging}").fetchone()
    n = int(row[0]) if row else 0
    with transaction(con):
        run_sql(con, name, {"vehicle_id": vehicle_id, "days": days})
    con.execute(f"DROP TABLE IF EXISTS temp.{staging}")
    return n


def _segments_staging(
    con: duckdb.DuckDBPyConnection, vehicle_id: str, days: list[date], segment_minutes: Sequence[int]
) -> None:
    run_sql(
        con,
        "segments",
        {"vehicle_id": vehicle_id, "days": days, "segment_minutes": [int(m) for m in segment_minutes]},
    )


def _rebuild(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: Iterable[date],
    rules: TripRules,
    table: str,
    stage: Callable[[list[date]], None],
    batch_days: int,
) -> int:
    """Stage ``table``'s rows of ``days`` from the telemetry, then replace those days in one transaction,
    ``batch_days`` days at a time; rows written.

    No telemetry (none logged, or all quarantined) stages no rows, so the write only deletes: a day whose
    upload vanished loses its rows instead of keeping stale ones.
    """
    n = 0
    for day_list in day_batches(days, batch_days):
        # The steps and the sums over them on one thread: a rebuild gives the same bits (single_threaded).
        with single_threaded(con):
            if load_telemetry_steps(con, lake_root, vehicle_id, day_list, rules):
                stage(day_list)
            else:
                _empty_staging(con, f"{table}_staging", table)
        n += _write(con, f"{table}_write", f"{table}_staging", vehicle_id, day_list)
        con.execute("DROP TABLE IF EXISTS temp.telemetry_steps")
    return n


def build_trips_range(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: Iterable[date],
    timezone: str,
    rules: TripRules = DEFAULT_RULES,
    batch_days: int = BATCH_DAYS,
) -> int:
    """Detect and write the trips of ``vehicle_id`` starting on any of ``days`` (local, ``timezone``).

    Returns the number of trip rows written. The days are built ``batch_days`` at a time; the rows
    are the same to the bit whatever the batch (``tests/warehouse/test_repeatable.py``).
    """
    n = _rebuild(
        con,
        lake_root,
        vehicle_id,
        days,
        rules,
        "trips",
        lambda d: _detect_trips(con, vehicle_id, d, timezone, rules),
        batch_days,
    )
    # Parking places and park times depend on the vehicle's other trips: refilled from all of them.
    with single_threaded(con), transaction(con):
        stage_dem_ends(con, vehicle_id, dem_path())  # EV_ENERGY_DEM's heights at the trip ends
        run_sql(con, "trip_places", {**rules.params(), "vehicle_id": vehicle_id})
    return n


def build_trips(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    day: date,
    timezone: str,
    rules: TripRules = DEFAULT_RULES,
) -> int:
    """Detect and write the trips of ``vehicle_id`` starting on local day ``day``; rows written."""
    return build_trips_range(con, lake_root, vehicle_id, [day], timezone, rules)


def build_segments_range(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: Iterable[date],
    rules: TripRules = DEFAULT_RULES,
    segment_minutes: Sequence[int] = SEGMENT_MINUTES,
    batch_days: int = BATCH_DAYS,
) -> int:
    """Cut the trips of ``days`` (already in ``trips``) into blocks and write them; rows written.

    Reads the same telemetry as the trips and uses the same ``rules``, so the per-step quantities
    are the trips' exactly. No time zone: lake partitions and ``trips.date`` are already local days.
    The days are built ``batch_days`` at a time, as the trips are.
    """
    return _rebuild(
        con,
        lake_root,
        vehicle_id,
        days,
        rules,
        "segments",
        lambda d: _segments_staging(con, vehicle_id, d, segment_minutes),
        batch_days,
    )


def build_segments(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    day: date,
    rules: TripRules = DEFAULT_RULES,
) -> int:
    """Write the 2/5/10-minute segments of the trips of ``vehicle_id`` on ``day``; rows written."""
    return build_segments_range(con, lake_root, vehicle_id, [day], rules)
