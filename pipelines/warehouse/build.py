"""Build the trips and segments of vehicle-days from the telemetry_1hz lake (SQL in ``sql/``).

Each call reads the Parquet partitions it needs once (the requested days plus their neighbours, see
:func:`pipelines.warehouse.lake.context_days`), computes the rows in temporary tables, then deletes
the requested vehicle-days and inserts the new rows in one transaction, so a rerun never duplicates
and a reader of the database never sees half a day. The ``*_range`` variants do many days, one SQL
pass per batch of :data:`BATCH_DAYS`, on the connection they are given; the single-day functions are
the same code with one day. What the assets run (:mod:`pipelines.warehouse.stage`) stages the same
passes with :func:`stage_pass` in worker processes and writes them with :func:`write_staged`
(:mod:`pipelines.warehouse.parts`). A day's rows are the same to the bit whichever days shared its
pass, and wherever the pass ran.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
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
    "refill_places",
    "stage_pass",
    "write_staged",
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


def _empty_staging(con: duckdb.DuckDBPyConnection, table: str) -> None:
    # Same columns as the target, no rows: the write step then only deletes (a day whose
    # telemetry vanished or was quarantined loses its rows).
    con.execute(f"CREATE OR REPLACE TEMP TABLE {table}_staging AS SELECT * FROM main.{table} LIMIT 0")


def stage_pass(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: list[date],
    timezone: str,
    rules: TripRules = DEFAULT_RULES,
    segment_minutes: Sequence[int] | None = SEGMENT_MINUTES,
) -> None:
    """Stage one pass: temp tables ``trips_staging`` and (unless ``segment_minutes`` is None)
    ``segments_staging``, the rows of ``vehicle_id``'s ``days`` computed from one read of their telemetry.

    The segments are cut from the trips just staged (``sql/segments.sql`` reads ``trips_staging``), not
    from the ``trips`` table: ``sql/trip_places.sql``, which later fills in ``trips``, changes none of
    the columns they read (trip id, day, start and end). ``con`` needs the trips and segments tables
    and the macros (:func:`pipelines.warehouse.store.create_tables` or ``ensure_schema``,
    :func:`pipelines.warehouse.runner.install_macros`).
    No telemetry (none logged, or all quarantined) stages no rows. On one DuckDB thread
    (:func:`single_threaded`), so a rebuild gives the same bits.
    """
    with single_threaded(con):
        if load_telemetry_steps(con, lake_root, vehicle_id, days, rules):
            run_sql(
                con, "trips", {**rules.params(), "vehicle_id": vehicle_id, "timezone": timezone, "days": days}
            )
            if segment_minutes is not None:
                _stage_segments(con, vehicle_id, days, segment_minutes)
        else:
            _empty_staging(con, "trips")
            if segment_minutes is not None:
                _empty_staging(con, "segments")
        con.execute("DROP TABLE IF EXISTS temp.telemetry_steps")


def _stage_segments(
    con: duckdb.DuckDBPyConnection, vehicle_id: str, days: list[date], segment_minutes: Sequence[int]
) -> None:
    run_sql(
        con,
        "segments",
        {"vehicle_id": vehicle_id, "days": days, "segment_minutes": [int(m) for m in segment_minutes]},
    )


def write_staged(con: duckdb.DuckDBPyConnection, table: str, vehicle_id: str, days: list[date]) -> int:
    """Replace ``table``'s rows of ``vehicle_id``'s ``days`` with ``<table>_staging`` in one transaction
    (``sql/<table>_write.sql``), then drop the staging table; rows written."""
    staging = f"{table}_staging"
    row = con.execute(f"SELECT count(*) FROM {staging}").fetchone()
    n = int(row[0]) if row else 0
    with transaction(con):
        run_sql(con, f"{table}_write", {"vehicle_id": vehicle_id, "days": days})
    con.execute(f"DROP TABLE IF EXISTS temp.{staging}")
    return n


def refill_places(con: duckdb.DuckDBPyConnection, vehicle_id: str, rules: TripRules = DEFAULT_RULES) -> None:
    """Fill in the trips' inputs that depend on the vehicle's other trips (``sql/trip_places.sql``:
    park times, parking places, the DEM's heights), from all of its trips in ``trips``."""
    with single_threaded(con), transaction(con):
        stage_dem_ends(con, vehicle_id, dem_path())  # EV_ENERGY_DEM's heights at the trip ends
        run_sql(con, "trip_places", {**rules.params(), "vehicle_id": vehicle_id})


def build_trips_range(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    days: Iterable[date],
    timezone: str,
    rules: TripRules = DEFAULT_RULES,
    batch_days: int = BATCH_DAYS,
) -> int:
    """Detect and write the trips of ``vehicle_id`` starting on any of ``days`` (local, ``timezone``),
    computed on ``con`` itself; returns the number of trip rows written.

    The days are built ``batch_days`` at a time; the rows are the same to the bit whatever the batch
    (``tests/warehouse/test_repeatable.py``) and as those of the stage's worker processes
    (:mod:`pipelines.warehouse.parts`).
    """
    n = 0
    for day_list in day_batches(days, batch_days):
        stage_pass(con, lake_root, vehicle_id, day_list, timezone, rules, segment_minutes=None)
        n += write_staged(con, "trips", vehicle_id, day_list)
    # Parking places and park times depend on the vehicle's other trips: refilled from all of them.
    refill_places(con, vehicle_id, rules)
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
    n = 0
    for day_list in day_batches(days, batch_days):
        with single_threaded(con):
            if load_telemetry_steps(con, lake_root, vehicle_id, day_list, rules):
                run_sql(con, "trips_staging_of_days", {"vehicle_id": vehicle_id, "days": day_list})
                _stage_segments(con, vehicle_id, day_list, segment_minutes)
                con.execute("DROP TABLE IF EXISTS temp.trips_staging")
            else:
                _empty_staging(con, "segments")
            con.execute("DROP TABLE IF EXISTS temp.telemetry_steps")
        n += write_staged(con, "segments", vehicle_id, day_list)
    return n


def build_segments(
    con: duckdb.DuckDBPyConnection,
    lake_root: Path,
    vehicle_id: str,
    day: date,
    rules: TripRules = DEFAULT_RULES,
) -> int:
    """Write the 2/5/10-minute segments of the trips of ``vehicle_id`` on ``day``; rows written."""
    return build_segments_range(con, lake_root, vehicle_id, [day], rules)
