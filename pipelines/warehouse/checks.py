"""Cross-table checks that a per-table GX suite cannot express."""

from __future__ import annotations

from typing import Any

import duckdb

from .runner import run_sql

__all__ = ["segments_sum_to_trips"]


def segments_sum_to_trips(con: duckdb.DuckDBPyConnection) -> list[dict[str, Any]]:
    """Offending rows of ``sql/checks/segments_sum_to_trips.sql`` (empty list = pass).

    Each row: ``trip_id``, ``segment_minutes``, ``quantity``, ``trip_value``, ``segments_value``.
    """
    cur = run_sql(con, "checks/segments_sum_to_trips")
    cols = [d[0] for d in cur.description]
    return [dict(zip(cols, row, strict=True)) for row in cur.fetchall()]
