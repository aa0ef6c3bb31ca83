"""Find the telemetry_1hz partitions of a vehicle's days in the Parquet lake, minus the quarantine."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import date, timedelta
from pathlib import Path

from pipelines.layout import LakeLayout
from pipelines.objectstore import ObjectPath
from pipelines.quality import quarantine

__all__ = ["context_days", "quarantined_days", "telemetry_files"]


def quarantined_days(lake_root: Path | ObjectPath, vehicle_id: str) -> set[date]:
    """Local days of ``vehicle_id`` recorded in the quarantine (empty when there is none)."""
    table = quarantine.load(lake_root)
    return {
        row["date"]
        for row in table.select(["vehicle_id", "date"]).to_pylist()
        if row["vehicle_id"] == vehicle_id
    }


def context_days(days: Iterable[date]) -> list[date]:
    """The days whose telemetry the trips of ``days`` need: each day, the one before and the one after.

    The day after keeps a trip that runs past local midnight whole; the day before tells whether the
    car was already driving at midnight (that trip belongs to the previous day, not a new one).
    """
    out: set[date] = set()
    for d in days:
        out.update((d - timedelta(days=1), d, d + timedelta(days=1)))
    return sorted(out)


def telemetry_files(lake_root: Path | ObjectPath, vehicle_id: str, days: Iterable[date]) -> list[str]:
    """Absolute paths (or ``s3://`` URIs) of the existing, non-quarantined Parquet files of
    ``vehicle_id`` on ``days``."""
    root = LakeLayout(LakeLayout(lake_root).root.resolve()).vehicle_telemetry(vehicle_id)
    bad = quarantined_days(lake_root, vehicle_id)
    files: list[str] = []
    for d in sorted(set(days)):
        if d in bad:
            continue
        files.extend(str(p) for p in sorted((root / f"date={d.isoformat()}").glob("*.parquet")))
    return files
