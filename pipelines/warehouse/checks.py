"""Cross-table checks that a per-table GX suite cannot express."""

from __future__ import annotations

from datetime import date
from typing import TYPE_CHECKING, Any

import duckdb

from .runner import run_sql

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["segments_frame", "segments_sum_to_trips", "trips_frame"]


def segments_sum_to_trips(con: duckdb.DuckDBPyConnection) -> list[dict[str, Any]]:
    """Offending rows of ``sql/checks/segments_sum_to_trips.sql`` (empty list = pass).

    Each row: ``trip_id``, ``segment_minutes``, ``quantity``, ``trip_value``, ``segments_value``.
    """
    cur = run_sql(con, "checks/segments_sum_to_trips")
    cols = [d[0] for d in cur.description]
    return [dict(zip(cols, row, strict=True)) for row in cur.fetchall()]


def trips_frame(con: duckdb.DuckDBPyConnection, vehicle_id: str, days: list[date]) -> pd.DataFrame:
    """The trips of ``days`` with ``wh_per_km``: the frame ``expectations/trips.json`` validates."""
    return run_sql(con, "checks/trips_frame", {"vehicle_id": vehicle_id, "days": list(days)}).df()


def segments_frame(con: duckdb.DuckDBPyConnection, vehicle_id: str, days: list[date]) -> pd.DataFrame:
    """The segments of ``days`` with ``mean_power_kw``: the frame ``expectations/segments.json`` validates."""
    return run_sql(con, "checks/segments_frame", {"vehicle_id": vehicle_id, "days": list(days)}).df()
