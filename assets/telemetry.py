"""``telemetry_1hz``: every vehicle-day's raw dumps decoded, resampled to 1 Hz, validated, stored."""

import dagster as dg

from assets.landing import raw_dumps
from assets.partitions import days_by_vehicle, vehicle_day_partitions
from assets.resources import Home, LandingZone
from pipelines.ingest.stage import ingest_vehicle_days

EXPECTATIONS_CHECK = "telemetry_1hz_expectations"
QUARANTINE_CHECK = "telemetry_1hz_quarantine"


@dg.asset(
    group_name="telemetry",
    partitions_def=vehicle_day_partitions,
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
                "Failing partitions are quarantined (lake/quarantine/telemetry_1hz.parquet) and left out "
                "downstream; the check blocks the downstream step only when no partition of the run passed."
            ),
        ),
        dg.AssetCheckSpec(
            QUARANTINE_CHECK,
            asset="telemetry_1hz",
            blocking=False,
            description="Warns when any partition of the run was quarantined; its metadata says which and why.",
        ),
    ],
)
def telemetry_1hz(
    context: dg.AssetExecutionContext, landing: LandingZone, home: Home
) -> dg.MaterializeResult:
    """1 Hz telemetry per vehicle and local day, as Hive-partitioned Parquet under
    `HOME/lake/telemetry_1hz/vehicle=<id>/date=<YYYY-MM-DD>/`.

    CAN frames are CRC-checked and decoded against the vehicle's signal database, GPS joined by UTC,
    power taken as the mean of per-frame V·I, current stored + = discharge. Each partition's ingest
    report (frames read, dropped and why, lapses, GPS loss) sits beside it under `lake/ingest_reports/`.
    Bad input never fails the run: it is named (file, line) in the logs and in the quarantine.
    """
    result = ingest_vehicle_days(
        landing.path,
        home.layout.root,
        days_by_vehicle(context.partition_keys),
        run_id=context.run_id,
        log=context.log,
    )
    return dg.MaterializeResult(
        metadata={
            "partitions": result.partitions,
            "partitions_with_data": result.with_data,
            "rows": result.rows,
            "quarantined": len(result.quarantined),
            "ingest_warnings": len(result.warnings),
            "first_warnings": dg.MetadataValue.md(
                "\n".join(f"- {w}" for w in result.warnings[:20]) or "none"
            ),
        },
        check_results=[
            dg.AssetCheckResult(
                check_name=EXPECTATIONS_CHECK,
                passed=result.any_passed,
                severity=dg.AssetCheckSeverity.ERROR,
                metadata={
                    "partitions_validated": result.with_data,
                    "partitions_passed": len(result.passed),
                    "failures": dg.MetadataValue.md(result.failures_markdown()),
                },
            ),
            dg.AssetCheckResult(
                check_name=QUARANTINE_CHECK,
                passed=not result.quarantined,
                severity=dg.AssetCheckSeverity.WARN,
                metadata={"quarantined": dg.MetadataValue.json(result.quarantined)},
            ),
        ],
    )
