"""``telemetry_1hz``: every vehicle-day's raw dumps decoded, resampled to 1 Hz, validated, stored."""

import dagster as dg

from assets.landing import raw_dumps
from assets.partitions import VehicleFilter, days_by_shard, shard_day_partitions
from assets.resources import Home, LandingZone
from pipelines import __version__
from pipelines.fleet import QUARANTINED, REFUSED, ingest_shard_days

EXPECTATIONS_CHECK = "telemetry_1hz_expectations"
QUARANTINE_CHECK = "telemetry_1hz_quarantine"


@dg.asset(
    group_name="telemetry",
    partitions_def=shard_day_partitions,
    deps=[raw_dumps],
    backfill_policy=dg.BackfillPolicy.single_run(),
    kinds={"parquet", "python"},
    check_specs=[
        dg.AssetCheckSpec(
            EXPECTATIONS_CHECK,
            asset="telemetry_1hz",
            blocking=True,
            description=(
                "GX suite expectations/telemetry_1hz.json over every partition of the run, in one pass. "
                "Failing partitions are quarantined (lake/quarantine/telemetry_1hz/, one object per shard) and left out "
                "downstream: a quarantine is data, not a failure. The check blocks the downstream step only "
                "when the suite could not judge the data (an expectation raised, or a table-level "
                "expectation such as a contract column failed)."
            ),
        ),
        dg.AssetCheckSpec(
            QUARANTINE_CHECK,
            asset="telemetry_1hz",
            blocking=False,
            description="Warns when any vehicle-day of the run was quarantined or refused; its metadata names "
            "the vehicles and days (from the warehouse table vehicle_days) and why.",
        ),
    ],
)
def telemetry_1hz(
    context: dg.AssetExecutionContext, config: VehicleFilter, landing: LandingZone, home: Home
) -> dg.MaterializeResult:
    """1 Hz telemetry per vehicle and local day, one Parquet object per shard-day,
    `HOME/lake/telemetry_1hz/date=<YYYY-MM-DD>/shard=<sNN>/part.parquet` (a row group per vehicle).

    Partitioned by local day × vehicle shard; the run config's `vehicles` names which vehicles of
    the shards to process (none: all). Only the vehicle-days with data (or processed before) are
    built, each replacing only its own rows in its shard-day object (each object written once per
    run), and each one's outcome is recorded in the warehouse table `vehicle_days` (status ok /
    quarantined / empty / refused, reason, files, run).

    CAN frames are CRC-checked and decoded against the vehicle's signal database, GPS joined by UTC,
    power taken as the mean of per-frame V·I, current stored + = discharge. Each vehicle-day's ingest
    report (frames read, dropped and why, lapses, GPS loss) is in its shard-day's
    `lake/ingest_reports/date=<D>/shard=<S>/reports.json`, keyed by vehicle.
    Bad input never fails the run: it is named (file, line) in the logs and in the quarantine.
    """
    shard_run = ingest_shard_days(
        landing.path,
        home.layout.root,
        days_by_shard(context.partition_keys),
        config.vehicles,
        run_id=context.run_id,
        code_version=__version__,
        log=context.log,
    )
    result = shard_run.telemetry
    quarantined = shard_run.vehicles_with(QUARANTINED)
    refused = shard_run.vehicles_with(REFUSED)
    return dg.MaterializeResult(
        metadata={
            "vehicles": len(shard_run.selection.run_days),
            "vehicle_filter": dg.MetadataValue.json(config.vehicles),
            "partitions": result.partitions,
            "partitions_with_data": result.with_data,
            "rows": result.rows,
            "quarantined": len(result.quarantined),
            "vehicles_refused": dg.MetadataValue.json(result.refused),
            "flagged_share": dg.MetadataValue.json(result.flagged_summary()),
            "ingest_warnings": len(result.warnings),
            "first_warnings": dg.MetadataValue.md(
                "\n".join(f"- {w}" for w in result.warnings[:20]) or "none"
            ),
        },
        check_results=[
            dg.AssetCheckResult(
                check_name=EXPECTATIONS_CHECK,
                passed=result.contract_held,
                severity=dg.AssetCheckSeverity.ERROR,
                metadata={
                    "partitions_validated": result.with_data,
                    "partitions_passed": len(result.passed),
                    "suite_errors": dg.MetadataValue.md(
                        "\n".join(f"- {e}" for e in result.suite_errors) or "none"
                    ),
                    "failures": dg.MetadataValue.md(result.failures_markdown()),
                },
            ),
            dg.AssetCheckResult(
                check_name=QUARANTINE_CHECK,
                passed=not quarantined and not refused,
                severity=dg.AssetCheckSeverity.WARN,
                metadata={
                    "quarantined": dg.MetadataValue.json(result.quarantined),
                    "vehicles_quarantined": dg.MetadataValue.json(quarantined),
                    "vehicles_refused": dg.MetadataValue.json(refused),
                },
            ),
        ],
    )
