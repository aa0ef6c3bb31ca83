"""The landing zone as a source asset: raw logger uploads that the pipeline reads and never writes."""

import dagster as dg

from assets.partitions import shard_day_partitions
from assets.resources import Home, LandingZone
from pipelines import settings
from pipelines.landing import fleet_freshness, freshness_table
from pipelines.warehouse.vehicle_days import last_day_not_ok, latest_vehicle_days

FRESHNESS_CHECK = "vehicles_uploading"

raw_dumps = dg.AssetSpec(
    key="raw_dumps",
    group_name="landing",
    partitions_def=shard_day_partitions,
    description=(
        "Raw uploads of the vehicles' loggers under `LANDING/<vehicle_id>/`: candump -L CAN logs "
        "(plain or gzip) with NMEA side files, Vector ASC/BLF, PEAK TRC, ASAM MF4, Leaf Spy Pro CSV "
        "or TUM i3 trip files, with an optional `vehicle.toml`. Read-only: the pipeline never modifies them."
    ),
    kinds={"file"},
)


@dg.asset_check(
    asset=raw_dumps.key,
    name=FRESHNESS_CHECK,
    blocking=False,
    description="Warns when a vehicle has uploaded nothing for EV_ENERGY_STALE_AFTER_HOURS (default 72 h): "
    "its logger, modem or owner needs a look. Metadata lists every vehicle with its newest upload and, "
    "from the warehouse table vehicle_days, its newest day ingested ok and the last day's status.",
)
def vehicles_uploading(landing: LandingZone, home: Home) -> dg.AssetCheckResult:
    """Freshness per vehicle: the age of the newest upload in each `LANDING/<vehicle_id>/` folder,
    beside what the pipeline last made of its days (`vehicle_days` in the published warehouse)."""
    rows = fleet_freshness(landing.path)
    stale = [r.vehicle_id for r in rows if r.stale]
    latest = latest_vehicle_days(home.layout.warehouse)
    return dg.AssetCheckResult(
        passed=not stale,
        severity=dg.AssetCheckSeverity.WARN,
        metadata={
            "vehicles": len(rows),
            "stale_vehicles": dg.MetadataValue.json(stale),
            "threshold_hours": settings.stale_after().total_seconds() / 3600,
            "last_day_not_ok": dg.MetadataValue.json(last_day_not_ok(latest)),
            "uploads": dg.MetadataValue.md(freshness_table(rows, latest)),
        },
    )
