"""Find the telemetry_1hz objects of a vehicle's days in the Parquet lake, minus the quarantine."""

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
    """Absolute paths (or ``s3://`` URIs) of the existing shard-day objects that hold ``vehicle_id``'s
    non-quarantined ``days``, in date order.

    An object holds the other vehicles of the shard too: a reader filters on ``vehicle_id``, which
    the row groups' statistics turn into reading this vehicle's row group only.
    """
    lake = LakeLayout(LakeLayout(lake_root).root.resolve())
    bad = quarantined_days(lake_root, vehicle_id)
    paths = (lake.partition(vehicle_id, d) for d in sorted(set(days)) if d not in bad)
    return [str(p) for p in paths if p.exists()]
