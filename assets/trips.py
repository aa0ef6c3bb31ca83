"""``trips`` and ``segments``: the warehouse tables the models are fitted on, built in DuckDB SQL."""

import dagster as dg

from pipelines.partitions import days_by_vehicle, trips_telemetry_mapping, vehicle_day_partitions
from pipelines.resources import Lake, LandingZone, WarehouseResource

# One writer at a time on the warehouse: DuckDB allows a single writing process per file.
WAREHOUSE_POOL = "warehouse"

# What every per-day warehouse asset shares: vehicle×day partitions, many of them per run, one writer.
PER_DAY_WAREHOUSE_ASSET = {
    "group_name": "trips",
    "partitions_def": vehicle_day_partitions,
    "backfill_policy": dg.BackfillPolicy.single_run(),
    "pool": WAREHOUSE_POOL,
    "kinds": {"duckdb", "sql"},
}


@dg.asset(
    **PER_DAY_WAREHOUSE_ASSET,
    deps=[dg.AssetDep("telemetry_1hz", partition_mapping=trips_telemetry_mapping)],
    check_specs=[
        dg.AssetCheckSpec(
            "trips_expectations",
            asset="trips",
            description="GX suite expectations/trips.json over the run's trips: unique keys, positive "
            "durations and distances, Wh/km in a physical range, shares within [0, 1].",
        )
    ],
)
def trips(
    context: dg.AssetExecutionContext, landing: LandingZone, lake: Lake, warehouse: WarehouseResource
) -> dg.MaterializeResult:
    """One row per detected trip (table `trips`), with the macro and hybrid regressors, energies
    (net, traction, regenerated), SOC and the data-quality evidence the screening weighs.

    A trip belongs to the local day it starts on and reads that day's and the next day's telemetry,
    so a drive past midnight stays whole. Quarantined telemetry partitions are left out. Each
    vehicle-day is replaced in one transaction; trip ids are stable across reruns.
    The rule that cuts trips is written in `sql/trips.sql`.
    """
    from pipelines.ingest import read_vehicle_config
    from pipelines.warehouse import build_trips_range
    from pipelines.warehouse.checks import trips_frame

    wh = warehouse.get()
    written = 0
    by_vehicle = days_by_vehicle(context.partition_keys)
    frames = []
    with wh.connect() as con:
        for vehicle_id, days in by_vehicle.items():
            tz = read_vehicle_config(landing.vehicle_dir(vehicle_id)).timezone
            written += build_trips_range(con, lake.root, vehicle_id, days, tz)
            frames.append(trips_frame(con, vehicle_id, days))
        wh.refresh_telemetry_view(con, lake.root)
        totals = con.execute(
            "SELECT count(*), coalesce(sum(distance_km), 0), coalesce(sum(energy_kwh), 0) FROM trips"
        ).fetchone()
    wh.publish()
    return dg.MaterializeResult(
        metadata={
            "trips_written": written,
            "vehicle_days": sum(len(d) for d in by_vehicle.values()),
            "warehouse_trips": totals[0],
            "warehouse_km": round(float(totals[1]), 1),
            "warehouse_kwh": round(float(totals[2]), 1),
        },
        check_results=[gx_check_result("trips_expectations", "trips", frames)],
    )


@dg.asset(
    **PER_DAY_WAREHOUSE_ASSET,
    deps=[trips],
    check_specs=[
        dg.AssetCheckSpec(
            "segments_expectations",
            asset="segments",
            description="GX suite expectations/segments.json over the run's segments.",
        ),
        dg.AssetCheckSpec(
            "segments_sum_to_trips",
            asset="segments",
            description="The additive quantities of every trip's segments (distance, time, energy, "
            "aero, kinetic terms, climb, descent) add up to the trip's (sql/checks/segments_sum_to_trips.sql).",
        ),
    ],
)
def segments(
    context: dg.AssetExecutionContext, lake: Lake, warehouse: WarehouseResource
) -> dg.MaterializeResult:
    """Consecutive 2, 5 and 10-minute blocks of every trip from its start (table `segments`), with
    the micro regressors (CMF⁺ and CMF⁻ apart); the last, shorter block is kept and flagged
    `partial`, so a trip's segments add up to the trip.
    """
    from pipelines.warehouse import build_segments_range, segments_sum_to_trips
    from pipelines.warehouse.checks import segments_frame

    wh = warehouse.get()
    written = 0
    by_vehicle = days_by_vehicle(context.partition_keys)
    frames = []
    with wh.connect() as con:
        for vehicle_id, days in by_vehicle.items():
            written += build_segments_range(con, lake.root, vehicle_id, days)
            frames.append(segments_frame(con, vehicle_id, days))
        offending = segments_sum_to_trips(con)
        counts = dict(
            con.execute("SELECT segment_minutes, count(*) FROM segments GROUP BY ALL ORDER BY 1").fetchall()
        )
    wh.publish()
    return dg.MaterializeResult(
        metadata={"segments_written": written, **{f"segments_{m}min": n for m, n in counts.items()}},
        check_results=[
            gx_check_result("segments_expectations", "segments", frames),
            dg.AssetCheckResult(
                check_name="segments_sum_to_trips",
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


def gx_check_result(check_name: str, suite: str, frames: list) -> dg.AssetCheckResult:
    """Run a GX suite over the frames the run wrote; the check's metadata says what failed."""
    import pandas as pd

    from pipelines.quality import validate_frame

    frame = (
        pd.concat([f for f in frames if len(f)], ignore_index=True) if any(len(f) for f in frames) else None
    )
    if frame is None:
        return dg.AssetCheckResult(check_name=check_name, passed=True, metadata={"rows": 0})
    outcome = validate_frame(frame, suite)
    return dg.AssetCheckResult(
        check_name=check_name,
        passed=outcome.success,
        metadata={"rows": outcome.rows, "report": dg.MetadataValue.md(outcome.report())},
    )
