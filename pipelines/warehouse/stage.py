"""The warehouse stage: the trips and the segments of many vehicle-days, validated and published.

The one entry the ``trips`` and ``segments`` assets call. Each vehicle's days are cut into passes of
16 days; worker processes compute each pass's trips and segments (``sql/trips.sql``,
``sql/segments.sql``) into Parquet parts (:mod:`pipelines.warehouse.parts`), and this process, the
build database's one writer, loads them. The ``trips`` step computes both tables' parts and loads the
trips; the ``segments`` step of the same run loads the segments parts (computing only those that are
missing). The rows each step wrote are validated by their GX suites, and the build database is
published for analysts once the step's rows are written.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from datetime import date
from itertools import chain, groupby
from pathlib import Path
from typing import Any

import pandas as pd

from pipelines import settings
from pipelines.quality import ValidationOutcome, validate_frame

from .build import BATCH_DAYS, refill_places
from .checks import segments_frame, segments_sum_to_trips, trips_frame
from .parts import Pass, RunParts, computed_passes, load_part, plan_passes, remove_stale_parts, run_parts
from .rules import DEFAULT_RULES, TripRules
from .runner import run_sql
from .store import Warehouse

__all__ = ["WarehouseStageResult", "build_segments_stage", "build_trips_stage"]


@dataclass
class WarehouseStageResult:
    """What one run of a warehouse stage did: for the asset's metadata and its checks."""

    written: int = 0  # rows this run wrote
    vehicle_days: int = 0
    row_count: int = 0  # rows of the whole table after the run
    summary: dict[str, Any] = field(default_factory=dict)
    validation: ValidationOutcome | None = None  # None when the run wrote no rows
    offending: list[dict[str, Any]] = field(default_factory=list)  # segments that do not add up


def _validate(frames: list[pd.DataFrame], suite: str) -> ValidationOutcome | None:
    kept = [f for f in frames if len(f)]
    return validate_frame(pd.concat(kept, ignore_index=True), suite) if kept else None


def _compute(
    warehouse: Warehouse,
    lake_root: Path,
    plan: list[Pass],
    parts: RunParts,
    rules: TripRules,
    workers: int | None,
) -> Iterator[tuple[Pass, dict[str, int]]]:
    return computed_passes(
        lake_root,
        plan,
        parts,
        rules,
        settings.duckdb_memory(),
        warehouse.layout.duckdb_temp_dir,
        settings.warehouse_workers() if workers is None else workers,
    )


def build_trips_stage(
    warehouse: Warehouse,
    lake_root: Path,
    days_by_vehicle: Mapping[str, list[date]],
    timezones: Mapping[str, str],
    rules: TripRules = DEFAULT_RULES,
    run_id: str | None = None,
    workers: int | None = None,
    batch_days: int = BATCH_DAYS,
) -> WarehouseStageResult:
    """Detect and write the trips of every vehicle's days, validate them, publish the warehouse.

    ``timezones``: each vehicle's IANA time zone (its days are local days there). The passes run on
    ``workers`` processes (default ``EV_ENERGY_WAREHOUSE_WORKERS``), each computing its trips and its
    segments into the parts of run ``run_id`` (:mod:`pipelines.warehouse.parts`); this process, the
    one writer, loads the trips parts as they come, refills each vehicle's parking places once its
    passes are loaded, and leaves the segments parts for :func:`build_segments_stage` of the same run.
    """
    result = WarehouseStageResult()
    frames = []
    parts, plan = run_parts(warehouse.layout, run_id), plan_passes(days_by_vehicle, timezones, batch_days)
    if run_id is not None:
        parts.clear()  # a retried step replaces what its failed attempt left
    remove_stale_parts(warehouse.layout, keep=parts)
    try:
        with warehouse.connect() as con:
            computed = _compute(warehouse, lake_root, plan, parts, rules, workers)
            for vehicle_id, vehicle_passes in groupby(computed, key=lambda pc: pc[0].vehicle_id):
                for p, _ in vehicle_passes:
                    result.written += load_part(con, parts, p, "trips", rules)
                # Parking places and park times depend on the vehicle's other trips: refilled from all of them.
                refill_places(con, vehicle_id, rules)
                result.vehicle_days += len(days_by_vehicle[vehicle_id])
                frames.append(trips_frame(con, vehicle_id, days_by_vehicle[vehicle_id]))
            warehouse.refresh_telemetry_view(con, lake_root)
            row_count, km, kwh = run_sql(con, "summary/trips").fetchone()
    finally:
        if run_id is None:
            parts.clear()  # nobody else can find a private folder's segments
    warehouse.publish()
    result.row_count = int(row_count)
    result.summary = {"warehouse_km": round(float(km), 1), "warehouse_kwh": round(float(kwh), 1)}
    result.validation = _validate(frames, "trips")
    return result


def build_segments_stage(
    warehouse: Warehouse,
    lake_root: Path,
    days_by_vehicle: Mapping[str, list[date]],
    timezones: Mapping[str, str],
    rules: TripRules = DEFAULT_RULES,
    run_id: str | None = None,
    workers: int | None = None,
    batch_days: int = BATCH_DAYS,
) -> WarehouseStageResult:
    """Write the 2/5/10-minute segments of every vehicle's days, check and publish them.

    Loads the segments parts :func:`build_trips_stage` of run ``run_id`` computed; the passes whose
    part is missing (the segments materialized without the trips, a run re-executed from its
    segments step) are computed again first, trips and all, on ``workers`` processes. The run's parts
    are removed once loaded. The trips of those days must already be written. ``batch_days``: days
    per pass, as the trips stage of the run had them.
    """
    result = WarehouseStageResult()
    frames = []
    parts, plan = run_parts(warehouse.layout, run_id), plan_passes(days_by_vehicle, timezones, batch_days)
    try:
        missing = [p for p in plan if not parts.path(p, "segments", rules).is_file()]
        have = [p for p in plan if p not in missing]
        with warehouse.connect() as con:
            computed = _compute(warehouse, lake_root, missing, parts, rules, workers)
            for p in chain(have, (p for p, _ in computed)):
                result.written += load_part(con, parts, p, "segments", rules)
            for vehicle_id, days in days_by_vehicle.items():
                result.vehicle_days += len(days)
                frames.append(segments_frame(con, vehicle_id, days))
            result.offending = segments_sum_to_trips(con)
            counts = dict(run_sql(con, "summary/segments").fetchall())
    finally:
        parts.clear()  # no later step reads them (a retry of this one computes them again)
    warehouse.publish()
    result.row_count = int(sum(counts.values()))
    result.summary = {f"segments_{m}min": int(n) for m, n in counts.items()}
    result.validation = _validate(frames, "segments")
    return result
