"""One vehicle's backfill as one run: its shard-day range and the vehicle filter every per-day asset takes.

Plain data, no Dagster: ``assets.partitions`` builds its run config from here, and ``ev-energy
shard-of`` prints the same for a UI user to paste into the launchpad.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from datetime import date

from pipelines.shards import shard_key, shard_of

# The per-day assets that take the vehicle filter: a filtered run gives each the same list.
FILTERED_ASSETS = ("telemetry_1hz", "trips", "segments")


def vehicle_filter_config(vehicles: Iterable[str]) -> dict:
    """The run config that gives every per-day asset the same vehicle filter (empty: all)."""
    config = {"vehicles": sorted(set(vehicles))}
    return {"ops": {name: {"config": config} for name in FILTERED_ASSETS}}


def range_keys(vehicle_id: str, first: date, last: date) -> tuple[str, str]:
    """The first and last shard-day partition keys of a vehicle's ``first``..``last``."""
    shard = shard_key(shard_of(vehicle_id))
    return f"{first.isoformat()}|{shard}", f"{last.isoformat()}|{shard}"


def launchpad_text(vehicle_id: str, first: date | None = None, last: date | None = None) -> str:
    """What a UI user needs to backfill one vehicle: its shard, the partition range, the run config."""
    shard = shard_key(shard_of(vehicle_id))
    lines = [f"vehicle {vehicle_id}: shard {shard}"]
    if first and last:
        start, end = range_keys(vehicle_id, first, last)
        lines.append(f"partition range (job vehicle_days): {start} ... {end}")
    lines.append(f"tag: ev-energy/vehicle={vehicle_id}")
    lines.append(f"tag: ev-energy/shard={shard}  (a cluster's queue runs one run per shard at a time)")
    # JSON is valid YAML: the launchpad's config editor takes it as is.
    lines.append("launchpad config:")
    lines.append(json.dumps(vehicle_filter_config([vehicle_id])))
    return "\n".join(lines)
