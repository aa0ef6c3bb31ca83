"""``trips`` and ``segments``: the warehouse tables the models are fitted on, built in DuckDB SQL."""

import dagster as dg

from pipelines.partitions import days_by_vehicle, trips_telemetry_mapping, vehicle_day_partitions
from pipelines.resources import Lake, LandingZone, WarehouseResource

# One writer at a time on the warehouse: DuckDB allows a single writing process per file.
WAREHOUSE_POOL = "warehouse"


@dg.asset(
    group_name="trips",
    partitions_def=vehicle_day_partitions,
    deps=[dg.AssetDep("telemetry_1hz", partition_mapping=trips_telemetry_mapping)],
    backfill_policy=dg.BackfillPolicy.single_run(),
    pool=WAREHOUSE_POOL,
    kinds={"duckdb", "sql"},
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

    wh = warehouse.get()
    written = 0
    by_vehicle = days_by_vehicle(context.partition_keys)
    with wh.connect() as con:
        for vehicle_id, days in by_vehicle.items():
            tz = read_vehicle_config(landing.vehicle_dir(vehicle_id)).timezone
            written += build_trips_range(con, lake.root, vehicle_id, days, tz)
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
        }
    )


@dg.asset(
    group_name="trips",
    partitions_def=vehicle_day_partitions,
    deps=[trips],
    backfill_policy=dg.BackfillPolicy.single_run(),
    pool=WAREHOUSE_POOL,
    kinds={"duckdb", "sql"},
)
def segments(
    context: dg.AssetExecutionContext, lake: Lake, warehouse: WarehouseResource
) -> dg.MaterializeResult:
    """Consecutive 2, 5 and 10-minute blocks of every trip from its start (table `segments`), with
    the micro regressors (CMF⁺ and CMF⁻ apart); the last, shorter block is kept and flagged
    `partial`, so a trip's segments add up to the trip.
    """
    from pipelines.warehouse import build_segments_range

    wh = warehouse.get()
    written = 0
    by_vehicle = days_by_vehicle(context.partition_keys)
    with wh.connect() as con:
        for vehicle_id, days in by_vehicle.items():
            written += build_segments_range(con, lake.root, vehicle_id, days)
        counts = dict(
            con.execute("SELECT segment_minutes, count(*) FROM segments GROUP BY ALL ORDER BY 1").fetchall()
        )
    wh.publish()
    return dg.MaterializeResult(
        metadata={"segments_written": written, **{f"segments_{m}min": n for m, n in counts.items()}}
    )
