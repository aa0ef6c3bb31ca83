"""Partitions: every per-day stage is partitioned by local calendar day × vehicle shard.

A fleet cannot be a partition dimension of its own: vehicles × days grows past what Dagster's
bookkeeping and UI carry (10 000 cars are 3.65 M partitions a year per asset; Dagster advises at most
100 000). So a partition is a *shard-day*, ``<date>|<shard>`` (shard = a stable hash of the vehicle id,
``pipelines.shards``, ``EV_ENERGY_SHARDS`` fixed at deploy), and which vehicles of the shard a run
processes rides in run config (:class:`VehicleFilter`: empty = every vehicle of the shard). The
per-vehicle-day state lives in the warehouse table ``vehicle_days``, not in Dagster.

``vehicle`` stays a dynamic partitions definition used only as a registry of the known vehicles (the
landing sensor adds them, the daily schedule reads them); no asset is partitioned by it.

The daily dimension starts on a literal date from settings (``EV_ENERGY_START_DATE``), never on what
lies in the landing zone, so loading the definitions reads no data and older uploads change nothing.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from datetime import date

import dagster as dg

from pipelines import settings
from pipelines.backfill import vehicle_filter_config
from pipelines.shards import shard_key, shard_keys, shard_of

VEHICLE = "vehicle"
DATE = "date"
SHARD = "shard"
# The tag that names the one vehicle of a backfill run: the UI's run list filters on it.
VEHICLE_TAG = "ev-energy/vehicle"
# The tag that names a run's one shard: a cluster's run queue lets one run per shard at a time
# (deploy/dagster-postgres.yaml, tag_concurrency_limits), because runs of one shard read, replace and
# write the same shard-day objects and a lock on one host's disk cannot serialise them across hosts.
SHARD_TAG = "ev-energy/shard"
RANGE_START_TAG = "dagster/asset_partition_range_start"
RANGE_END_TAG = "dagster/asset_partition_range_end"

vehicle_registry = dg.DynamicPartitionsDefinition(name=VEHICLE)

daily_partitions = dg.DailyPartitionsDefinition(
    start_date=settings.partitions_start_date().isoformat(),
    timezone=settings.default_timezone(),
    end_offset=0,
)

shard_partitions = dg.StaticPartitionsDefinition(shard_keys())

shard_day_partitions = dg.MultiPartitionsDefinition({DATE: daily_partitions, SHARD: shard_partitions})

# The trips of day D read the telemetry of D−1, D and D+1: D+1 so a trip that runs past midnight stays
# whole, D−1 so a trip already running at midnight is not taken for a new one starting at 00:00. A
# vehicle never leaves its shard, so the shard maps to itself.
trips_telemetry_mapping = dg.MultiPartitionMapping(
    {
        DATE: dg.DimensionPartitionMapping(
            DATE, dg.TimeWindowPartitionMapping(start_offset=-1, end_offset=1)
        ),
        SHARD: dg.DimensionPartitionMapping(SHARD, dg.IdentityPartitionMapping()),
    }
)


class VehicleFilter(dg.Config):
    """Which vehicles of the run's shards to process: none named = every vehicle of the shards."""

    vehicles: list[str] = []  # noqa: RUF012 (pydantic copies a mutable default per instance)


def shard_day_key(shard: str, day: date) -> dg.MultiPartitionKey:
    """The multi-partition key Dagster uses (dimensions in alphabetical order: ``2013-01-05|s03``)."""
    return dg.MultiPartitionKey({DATE: day.isoformat(), SHARD: shard})


def days_by_shard(partition_keys: Iterable[str]) -> dict[str, list[date]]:
    """Group the run's shard-day keys by shard, days sorted: asset bodies handle many keys at once."""
    grouped: dict[str, list[date]] = defaultdict(list)
    for key in partition_keys:
        dims = shard_day_partitions.get_partition_key_from_str(str(key)).keys_by_dimension
        grouped[dims[SHARD]].append(date.fromisoformat(dims[DATE]))
    return {shard: sorted(days) for shard, days in sorted(grouped.items())}


def partition_range_tags(shard: str, first: date, last: date) -> dict[str, str]:
    """Run tags that make one run cover the days ``first``..``last`` of one shard.

    A multi-partition range is a rectangle (dates × a run of shards); one shard per run keeps it
    exact, and the asset bodies receive every key in ``context.partition_keys``; :data:`SHARD_TAG`
    lets the run queue serialise the runs of one shard.
    """
    return {
        RANGE_START_TAG: str(shard_day_key(shard, first)),
        RANGE_END_TAG: str(shard_day_key(shard, last)),
        SHARD_TAG: shard,
    }


def shard_backfill(
    shard: str, first: date, last: date, vehicles: Sequence[str]
) -> tuple[dict[str, str], dict]:
    """Tags and run config of one shard run: the shard-days ``first|S``..``last|S``, processing only
    ``vehicles`` (a one-vehicle run is tagged with its vehicle, for the UI's run list)."""
    tags = partition_range_tags(shard, first, last)
    if len(vehicles) == 1:
        tags[VEHICLE_TAG] = vehicles[0]
    return tags, vehicle_filter_config(vehicles)


def vehicle_backfill(vehicle_id: str, first: date, last: date) -> tuple[dict[str, str], dict]:
    """Tags and run config of the one run that backfills one vehicle's ``first``..``last``.

    The run covers the shard-days ``first|shard(V)``..``last|shard(V)`` and processes only ``V``:
    what ``ev-energy run --vehicle V --start A --end B`` launches, and what a launchpad user types.
    """
    return shard_backfill(shard_key(shard_of(vehicle_id)), first, last, [vehicle_id])
