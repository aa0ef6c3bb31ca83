"""Partitions: every per-day stage is partitioned by vehicle (dynamic) × local calendar day.

The daily dimension starts on a literal date from settings (``EV_ENERGY_START_DATE``), never on what
lies in the landing zone, so loading the definitions reads no data and older uploads change nothing.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from datetime import date

import dagster as dg

from pipelines import settings

VEHICLE = "vehicle"
DATE = "date"

vehicle_partitions = dg.DynamicPartitionsDefinition(name=VEHICLE)

daily_partitions = dg.DailyPartitionsDefinition(
    start_date=settings.partitions_start_date().isoformat(),
    timezone=settings.default_timezone(),
    end_offset=0,
)

vehicle_day_partitions = dg.MultiPartitionsDefinition({DATE: daily_partitions, VEHICLE: vehicle_partitions})

# The trips of day D read the telemetry of D−1, D and D+1: D+1 so a trip that runs past midnight stays
# whole, D−1 so a trip already running at midnight is not taken for a new one starting at 00:00.
trips_telemetry_mapping = dg.MultiPartitionMapping(
    {
        DATE: dg.DimensionPartitionMapping(
            DATE, dg.TimeWindowPartitionMapping(start_offset=-1, end_offset=1)
        ),
        VEHICLE: dg.DimensionPartitionMapping(VEHICLE, dg.IdentityPartitionMapping()),
    }
)


def vehicle_day_key(vehicle_id: str, day: date) -> str:
    """The multi-partition key string Dagster uses (dimensions in alphabetical order)."""
    return dg.MultiPartitionKey({DATE: day.isoformat(), VEHICLE: vehicle_id})


def days_by_vehicle(partition_keys: Iterable[str]) -> dict[str, list[date]]:
    """Group the run's vehicle×day keys by vehicle, days sorted: asset bodies handle many keys at once."""
    grouped: dict[str, list[date]] = defaultdict(list)
    for key in partition_keys:
        dims = vehicle_day_partitions.get_partition_key_from_str(str(key)).keys_by_dimension
        grouped[dims[VEHICLE]].append(date.fromisoformat(dims[DATE]))
    return {vehicle: sorted(days) for vehicle, days in sorted(grouped.items())}


def partition_range_tags(vehicle_id: str, first: date, last: date) -> dict[str, str]:
    """Run tags that make one run cover the days ``first``..``last`` of one vehicle.

    A multi-partition range is a rectangle (dates × a run of vehicles), so one vehicle per run keeps
    it exact; the asset bodies then receive every key in ``context.partition_keys``.
    """
    return {
        "dagster/asset_partition_range_start": str(vehicle_day_key(vehicle_id, first)),
        "dagster/asset_partition_range_end": str(vehicle_day_key(vehicle_id, last)),
    }
