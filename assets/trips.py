"""``trips`` and ``segments``: the warehouse tables the models are fitted on, built in DuckDB SQL."""

import dagster as dg

from assets.partitions import VehicleFilter, days_by_shard, shard_day_partitions, trips_telemetry_mapping
from assets.resources import Home, LandingZone
from pipelines import vehicles
from pipelines.fleet import days_of_run
from pipelines.quality import ValidationOutcome
from pipelines.warehouse import WarehouseStageResult, build_segments_stage, build_trips_stage
from pipelines.warehouse.sql import load_sql

# One writer at a time on the warehouse: DuckDB allows a single writing process per file.
WAREHOUSE_POOL = "warehouse"
TRIPS_CHECK = "trips_expectations"
SEGMENTS_CHECK = "segments_expectations"
SEGMENTS_SUM_CHECK = "segments_sum_to_trips"


def _rule(table: str) -> dict[str, dg.MetadataValue]:
    """The SQL that builds ``table``, for the asset's page: the rule is the code. On the definition,
    not on each materialization: Dagster copies a multi-partition materialization's metadata onto
    every partition's event (13 KB of SQL, 727 times, in the two-year backfill's trips step)."""
    return {"rule": dg.MetadataValue.md(f"```sql\n{load_sql(table).strip()}\n```")}


# What every per-day warehouse asset shares: shard-day partitions, many of them per run, one writer.
PER_DAY_WAREHOUSE_ASSET = {
    "group_name": "trips",
    "partitions_def": shard_day_partitions,
    "backfill_policy": dg.BackfillPolicy.single_run(),
    "pool": WAREHOUSE_POOL,
    "kinds": {"duckdb", "sql"},
}


@dg.asset(
    **PER_DAY_WAREHOUSE_ASSET,
    metadata=_rule("trips"),
    deps=[dg.AssetDep("telemetry_1hz", partition_mapping=trips_telemetry_mapping)],
    check_specs=[
        dg.AssetCheckSpec(
            TRIPS_CHECK,
            asset="trips",
            description="GX suite expectations/trips.json over the run's trips: unique keys, positive "
            "durations and distances, Wh/km in a physical range, shares within [0, 1].",
        )
    ],
)
def trips(
    context: dg.AssetExecutionContext, config: VehicleFilter, landing: LandingZone, home: Home
) -> dg.MaterializeResult:
    """One row per detected trip (table `trips`), with the macro and hybrid regressors, energies
    (net, traction, regenerated), SOC and the data-quality evidence the screening weighs.

    A trip belongs to the local day it starts on and reads that day's and the next day's telemetry,
    so a drive past midnight stays whole. Quarantined telemetry partitions are left out. Each
    vehicle-day is replaced in one transaction; trip ids are stable across reruns. Only the
    vehicles of the run's filter (none named: every vehicle of its shards) are touched.
    The rule that cuts trips is `sql/trips.sql`, shown in full in the asset's definition metadata.
    Worker processes compute the trips and the segments of each 16-day pass; this step loads the
    trips and leaves the segments for the `segments` step of the same run (docs/warehouse.md).
    """
    result = build_trips_stage(
        home.warehouse(), home.lake_root, *_run_days(context, config, landing, home), run_id=context.run_id
    )
    return dg.MaterializeResult(
        metadata=_metadata(result, {"trips_written": result.written}),
        check_results=[_gx_check(TRIPS_CHECK, result.validation)],
    )


@dg.asset(
    **PER_DAY_WAREHOUSE_ASSET,
    metadata=_rule("segments"),
    deps=[trips],
    check_specs=[
        dg.AssetCheckSpec(
            SEGMENTS_CHECK,
            asset="segments",
            description="GX suite expectations/segments.json over the run's segments.",
        ),
        dg.AssetCheckSpec(
            SEGMENTS_SUM_CHECK,
            asset="segments",
            description="The additive quantities of every trip's segments (distance, time, energy, "
            "aero, kinetic terms, climb, descent) add up to the trip's (sql/checks/segments_sum_to_trips.sql).",
        ),
    ],
)
def segments(
    context: dg.AssetExecutionContext, config: VehicleFilter, landing: LandingZone, home: Home
) -> dg.MaterializeResult:
    """Consecutive 2, 5 and 10-minute blocks of every trip from its start (table `segments`), with
    the micro regressors (CMF⁺ and CMF⁻ apart); the last, shorter block is kept and flagged
    `partial`, so a trip's segments add up to the trip. The rule is `sql/segments.sql`, shown in full
    in the asset's definition metadata. Loads what the `trips` step of the same run computed; a pass
    without its part (segments materialized alone) is computed again.
    """
    result = build_segments_stage(
        home.warehouse(), home.lake_root, *_run_days(context, config, landing, home), run_id=context.run_id
    )
    offending = result.offending
    return dg.MaterializeResult(
        metadata=_metadata(result, {"segments_written": result.written}),
        check_results=[
            _gx_check(SEGMENTS_CHECK, result.validation),
            dg.AssetCheckResult(
                check_name=SEGMENTS_SUM_CHECK,
                passed=not offending,
                metadata={
                    "offending": len(offending),
                    "examples": dg.MetadataValue.json(
                        [{k: str(v) for k, v in r.items()} for r in offending[:10]]
                    ),
                },
            ),
        ],
    )


def _run_days(
    context: dg.AssetExecutionContext, config: VehicleFilter, landing: LandingZone, home: Home
) -> tuple[dict[str, list], dict[str, str]]:
    """The run's days by vehicle and the vehicles' time zones (both steps of a run get the same)."""
    by_vehicle = days_of_run(
        landing.path, home.layout.root, days_by_shard(context.partition_keys), config.vehicles, context.run_id
    )
    return by_vehicle, vehicles.timezones(landing.path, by_vehicle)


def _metadata(result: WarehouseStageResult, written: dict[str, int]) -> dict:
    """The stage's figures and the table's row count."""
    return {
        **written,
        "vehicle_days": result.vehicle_days,
        **result.summary,
        "dagster/row_count": result.row_count,
    }


def _gx_check(check_name: str, outcome: ValidationOutcome | None) -> dg.AssetCheckResult:
    """A GX suite's outcome as the check's result; a run that wrote no rows passes with 0 rows."""
    if outcome is None:
        return dg.AssetCheckResult(check_name=check_name, passed=True, metadata={"rows": 0})
    return dg.AssetCheckResult(
        check_name=check_name,
        passed=outcome.success,
        metadata={"rows": outcome.rows, "report": dg.MetadataValue.md(outcome.report())},
    )
