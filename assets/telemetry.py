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
                "downstream: a quarantine is data, not a failure. The check blocks the downstream step only "
                "when the suite could not judge the data (an expectation raised, or a table-level "
                "expectation such as a contract column failed)."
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
            "vehicles_refused": dg.MetadataValue.json(result.refused),
            "flagged_share_by_day": dg.MetadataValue.json(result.flagged),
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
                passed=not result.quarantined,
                severity=dg.AssetCheckSeverity.WARN,
                metadata={"quarantined": dg.MetadataValue.json(result.quarantined)},
            ),
        ],
    )
