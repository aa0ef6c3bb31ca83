"""Trips, segments and the analysts' DuckDB warehouse (SQL in the repository's ``sql/``).

Public API (wired into Dagster by ``assets``):

- :class:`Warehouse` — build database, ``connect()``, ``publish()``, ``refresh_telemetry_view()``.
- :func:`build_trips`, :func:`build_trips_range` — trip detection per vehicle and local day(s).
- :func:`build_segments`, :func:`build_segments_range` — 2/5/10-minute segments of those trips.
- :func:`build_trips_stage`, :func:`build_segments_stage` — what the assets run: many vehicles' days,
  computed by worker processes into Parquet parts (``parts.py``), loaded by the one writer, validated
  and published (``stage.py``).
- :func:`segments_sum_to_trips` — the cross-table check (``sql/checks/segments_sum_to_trips.sql``).
- :func:`trips_frame`, :func:`segments_frame` — the frames the GX suites validate.
- :func:`load_sql` — read a file from ``sql/``.
"""

from .build import (
    build_segments,
    build_segments_range,
    build_trips,
    build_trips_range,
)
from .checks import segments_frame, segments_sum_to_trips, trips_frame
from .rules import DEFAULT_RULES, SEGMENT_MINUTES, TripRules
from .sql import load_sql
from .stage import WarehouseStageResult, build_segments_stage, build_trips_stage
from .store import Warehouse, WarehouseBusyError, ensure_schema, refresh_telemetry_view

__all__ = [
    "DEFAULT_RULES",
    "SEGMENT_MINUTES",
    "TripRules",
    "Warehouse",
    "WarehouseBusyError",
    "WarehouseStageResult",
    "build_segments",
    "build_segments_range",
    "build_segments_stage",
    "build_trips",
    "build_trips_range",
    "build_trips_stage",
    "ensure_schema",
    "load_sql",
    "refresh_telemetry_view",
    "segments_frame",
    "segments_sum_to_trips",
    "trips_frame",
]
