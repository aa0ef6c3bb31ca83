"""The landing zone as a source asset: raw logger uploads that the pipeline reads and never writes."""

import dagster as dg

from assets.partitions import vehicle_day_partitions
from assets.resources import LandingZone
from pipelines import settings
from pipelines.landing import fleet_freshness, freshness_table

FRESHNESS_CHECK = "vehicles_uploading"

raw_dumps = dg.AssetSpec(
    key="raw_dumps",
    group_name="landing",
    partitions_def=vehicle_day_partitions,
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
    "its logger, modem or owner needs a look. Metadata lists every vehicle with its newest upload.",
)
def vehicles_uploading(landing: LandingZone) -> dg.AssetCheckResult:
    """Freshness per vehicle: the age of the newest upload in each `LANDING/<vehicle_id>/` folder."""
    rows = fleet_freshness(landing.path)
    stale = [r.vehicle_id for r in rows if r.stale]
    return dg.AssetCheckResult(
        passed=not stale,
        severity=dg.AssetCheckSeverity.WARN,
        metadata={
            "vehicles": len(rows),
            "stale_vehicles": dg.MetadataValue.json(stale),
            "threshold_hours": settings.stale_after().total_seconds() / 3600,
            "uploads": dg.MetadataValue.md(freshness_table(rows)),
        },
    )
