"""The warehouse stage: the trips and the segments of many vehicle-days, validated and published.

The one entry the ``trips`` and ``segments`` assets call. Each vehicle's days are built in one SQL pass
(``sql/trips.sql``, ``sql/segments.sql``), the rows this run wrote are validated by their GX suites,
and the build database is published for analysts once the whole run is written.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

import pandas as pd

from pipelines.quality import ValidationOutcome, validate_frame

from .build import build_segments_range, build_trips_range
from .checks import segments_frame, segments_sum_to_trips, trips_frame
from .rules import DEFAULT_RULES, TripRules
from .runner import run_sql
from .sql import load_sql
from .store import Warehouse

__all__ = ["SEGMENTS_RULE", "TRIPS_RULE", "WarehouseStageResult", "build_segments_stage", "build_trips_stage"]

TRIPS_RULE = "trips"
SEGMENTS_RULE = "segments"


@dataclass
class WarehouseStageResult:
    """What one run of a warehouse stage did: for the asset's metadata and its checks."""

    table: str
    written: int = 0  # rows this run wrote
    vehicle_days: int = 0
    row_count: int = 0  # rows of the whole table after the run
    summary: dict[str, Any] = field(default_factory=dict)
    validation: ValidationOutcome | None = None  # None when the run wrote no rows
    offending: list[dict[str, Any]] = field(default_factory=list)  # segments that do not add up

    @property
    def rule_sql(self) -> str:
        """The SQL that builds this table, for the UI: the rule is the code."""
        return load_sql(self.table)


def _validate(frames: list[pd.DataFrame], suite: str) -> ValidationOutcome | None:
    kept = [f for f in frames if len(f)]
    return validate_frame(pd.concat(kept, ignore_index=True), suite) if kept else None


def build_trips_stage(
    warehouse: Warehouse,
    lake_root: Path,
    days_by_vehicle: Mapping[str, list[date]],
    timezones: Mapping[str, str],
    rules: TripRules = DEFAULT_RULES,
) -> WarehouseStageResult:
    """Detect and write the trips of every vehicle's days, validate them, publish the warehouse.

    ``timezones``: each vehicle's IANA time zone (its days are local days there).
    """
    result = WarehouseStageResult(TRIPS_RULE)
    frames = []
    with warehouse.connect() as con:
        for vehicle_id, days in days_by_vehicle.items():
            result.written += build_trips_range(
                con, lake_root, vehicle_id, days, timezones[vehicle_id], rules
            )
            result.vehicle_days += len(days)
            frames.append(trips_frame(con, vehicle_id, days))
        warehouse.refresh_telemetry_view(con, lake_root)
        row_count, km, kwh = run_sql(con, "summary/trips").fetchone()
    warehouse.publish()
    result.row_count = int(row_count)
    result.summary = {"warehouse_km": round(float(km), 1), "warehouse_kwh": round(float(kwh), 1)}
    result.validation = _validate(frames, "trips")
    return result


def build_segments_stage(
    warehouse: Warehouse,
    lake_root: Path,
    days_by_vehicle: Mapping[str, list[date]],
    rules: TripRules = DEFAULT_RULES,
) -> WarehouseStageResult:
    """Cut the trips of every vehicle's days into 2/5/10-minute segments, check and publish them.

    The trips must already be written (the ``trips`` stage of the same days runs first).
    """
    result = WarehouseStageResult(SEGMENTS_RULE)
    frames = []
    with warehouse.connect() as con:
        for vehicle_id, days in days_by_vehicle.items():
            result.written += build_segments_range(con, lake_root, vehicle_id, days, rules)
            result.vehicle_days += len(days)
            frames.append(segments_frame(con, vehicle_id, days))
        result.offending = segments_sum_to_trips(con)
        counts = dict(run_sql(con, "summary/segments").fetchall())
    warehouse.publish()
    result.row_count = int(sum(counts.values()))
    result.summary = {f"segments_{m}min": int(n) for m, n in counts.items()}
    result.validation = _validate(frames, "segments")
    return result
