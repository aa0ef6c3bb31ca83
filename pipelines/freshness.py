"""Which vehicles stopped uploading: the newest file of each vehicle folder against a threshold."""

from __future__ import annotations

import os
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path


@dataclass(frozen=True)
class VehicleFreshness:
    vehicle_id: str
    newest_upload: datetime | None
    age: timedelta | None
    stale: bool


def stale_after() -> timedelta:
    """``EV_ENERGY_STALE_AFTER_HOURS`` (default 72): a vehicle silent this long is flagged."""
    return timedelta(hours=float(os.environ.get("EV_ENERGY_STALE_AFTER_HOURS", "72")))


def vehicle_freshness(
    vehicle_dir: Path, now: datetime | None = None, threshold: timedelta | None = None
) -> VehicleFreshness:
    now = now or datetime.now(UTC)
    threshold = threshold or stale_after()
    mtimes = [
        p.stat().st_mtime
        for p in vehicle_dir.rglob("*")
        if p.is_file() and not p.name.startswith(".") and p.name != "vehicle.toml"
    ]
    if not mtimes:
        return VehicleFreshness(vehicle_dir.name, None, None, True)
    newest = datetime.fromtimestamp(max(mtimes), UTC)
    age = now - newest
    return VehicleFreshness(vehicle_dir.name, newest, age, age > threshold)
