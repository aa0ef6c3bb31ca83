"""``telemetry_1hz``: every vehicle-day's raw dumps decoded, resampled to 1 Hz, validated, stored."""

from pathlib import Path

import dagster as dg

from assets.landing import raw_dumps
from pipelines.partitions import days_by_vehicle, vehicle_day_partitions
from pipelines.quality import quarantine
from pipelines.quality.telemetry import judge_partitions
from pipelines.resources import Lake, LandingZone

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
    context: dg.AssetExecutionContext, landing: LandingZone, lake: Lake
) -> dg.MaterializeResult:
    """1 Hz telemetry per vehicle and local day, as Hive-partitioned Parquet under
    `HOME/lake/telemetry_1hz/vehicle=<id>/date=<YYYY-MM-DD>/`.

    CAN frames are CRC-checked and decoded against the vehicle's signal database, GPS joined by UTC,
    power taken as the mean of per-frame V·I, current stored + = discharge. Each partition's ingest
    report (frames read, dropped and why, lapses, GPS loss) sits beside it under `lake/ingest_reports/`.
    Bad input never fails the run: it is named (file, line) in the logs and in the quarantine.
    """
    from pipelines.ingest import build_telemetry_day, read_vehicle_config, write_partition
    from pipelines.ingest.discover import build_index

    tables, reports, ingest_errors, warnings = {}, {}, {}, []
    for vehicle_id, days in days_by_vehicle(context.partition_keys).items():
        vehicle_dir = landing.vehicle_dir(vehicle_id)
        config = read_vehicle_config(vehicle_dir)
        entries = build_index(vehicle_dir, config, _index_path(lake, vehicle_id))
        for day in days:
            result = build_telemetry_day(vehicle_dir, config, day, entries=entries)
            tables[(vehicle_id, day)] = result.table
            reports[(vehicle_id, day)] = result.report
            for issue in result.issues:
                text = f"{vehicle_id} {day}: {issue}"
                if issue.severity == "error":
                    ingest_errors.setdefault((vehicle_id, day), []).append(str(issue))
                    context.log.error(text)
                else:
                    warnings.append(text)
                    context.log.warning(text)

    verdict = judge_partitions(tables, reports, run_id=context.run_id)
    for (vehicle_id, day), table in tables.items():
        write_partition(lake.root, vehicle_id, day, table, reports[(vehicle_id, day)])
    # An ingest error quarantines a day only when it left the day without data: an unreadable file
    # beside good ones is named in the log, but must not hold back the day the good files make.
    entries = verdict.quarantined + [
        quarantine.QuarantineEntry(v, d, "ingest error", "\n".join(msgs), context.run_id)
        for (v, d), msgs in ingest_errors.items()
        if tables[(v, d)].num_rows == 0
    ]
    quarantine.update(lake.root, validated=tables.keys(), entries=entries)

    bad = {f"{e.vehicle_id}|{e.date}": e.reason for e in entries}
    with_rows = [k for k, t in tables.items() if t.num_rows > 0]
    passed_any = bool(verdict.passed) or not with_rows
    return dg.MaterializeResult(
        metadata={
            "partitions": len(tables),
            "partitions_with_data": len(with_rows),
            "rows": sum(t.num_rows for t in tables.values()),
            "quarantined": len(entries),
            "ingest_warnings": len(warnings),
            "first_warnings": dg.MetadataValue.md("\n".join(f"- {w}" for w in warnings[:20]) or "none"),
        },
        check_results=[
            dg.AssetCheckResult(
                check_name=EXPECTATIONS_CHECK,
                passed=passed_any,
                severity=dg.AssetCheckSeverity.ERROR,
                metadata={
                    "partitions_validated": len(with_rows),
                    "partitions_passed": len(verdict.passed),
                    "failures": dg.MetadataValue.md(_failures_md(verdict.outcome.partition_failures, bad)),
                },
            ),
            dg.AssetCheckResult(
                check_name=QUARANTINE_CHECK,
                passed=not entries,
                severity=dg.AssetCheckSeverity.WARN,
                metadata={"quarantined": dg.MetadataValue.json(bad)},
            ),
        ],
    )


def _index_path(lake: Lake, vehicle_id: str) -> Path:
    return lake.state_dir / "file_index" / f"{vehicle_id}.json"


def _failures_md(partition_failures: dict, reasons: dict[str, str]) -> str:
    if not reasons:
        return "All partitions met the suite."
    lines = ["| partition | reason |", "|---|---|"]
    lines += [f"| {key} | {reason} |" for key, reason in sorted(reasons.items())]
    details = [
        f"- **{key}**: " + "; ".join(f.describe() for f in failures)
        for key, failures in sorted(partition_failures.items())
    ]
    return "\n".join([*lines, "", *details[:50]])


__all__ = ["telemetry_1hz"]
