"""The landing zone as a source asset: raw logger uploads that the pipeline reads and never writes."""

import dagster as dg

from pipelines.partitions import vehicle_day_partitions
from pipelines.resources import LandingZone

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
    name="vehicles_uploading",
    blocking=False,
    description="Warns when a vehicle has uploaded nothing for EV_ENERGY_STALE_AFTER_HOURS (default 72 h): "
    "its logger, modem or owner needs a look. Metadata lists every vehicle with its newest upload.",
)
def vehicles_uploading(landing: LandingZone) -> dg.AssetCheckResult:
    """Freshness per vehicle: the age of the newest file in each `LANDING/<vehicle_id>/` folder."""
    from pipelines.freshness import stale_after, vehicle_freshness

    rows = [vehicle_freshness(landing.vehicle_dir(v)) for v in landing.vehicle_ids()]
    stale = [r.vehicle_id for r in rows if r.stale]
    table = ["| vehicle | newest upload (UTC) | age (h) | stale |", "|---|---|---|---|"] + [
        f"| {r.vehicle_id} | {r.newest_upload:%Y-%m-%d %H:%M} | {r.age.total_seconds() / 3600:.1f} | "
        f"{'yes' if r.stale else 'no'} |"
        if r.newest_upload
        else f"| {r.vehicle_id} | never | - | yes |"
        for r in rows
    ]
    return dg.AssetCheckResult(
        passed=not stale,
        severity=dg.AssetCheckSeverity.WARN,
        metadata={
            "vehicles": len(rows),
            "stale_vehicles": dg.MetadataValue.json(stale),
            "threshold_hours": stale_after().total_seconds() / 3600,
            "uploads": dg.MetadataValue.md("\n".join(table)),
        },
    )
