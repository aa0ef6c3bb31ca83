"""The sensors: new files in the landing zone become runs; finished vehicle-day runs trigger the models.

What changed and which days it touches is decided in ``pipelines.landing``, how that groups into
shard-day runs in ``pipelines.fleet``; this module turns that plan into run requests (one per shard
and span of days, naming the vehicles whose files changed) and registry requests (new vehicles).
"""

import json

import dagster as dg

from assets.jobs import models_job, vehicle_days_job
from assets.partitions import partition_range_tags, vehicle_filter_config, vehicle_registry
from assets.resources import Home, LandingZone
from pipelines.fleet import shard_runs
from pipelines.landing import (
    LandingPlan,
    days_touched,
    fingerprint_landing,
    load_cursor,
    load_ingested,
    plan_landing,
    rebuild_window,
)


def run_requests_for(plan: LandingPlan) -> list[dg.RunRequest]:
    """One run per shard and span of days that the changed files touch (with the day before), for the
    vehicles whose files changed; the run key hashes those files, so a tick seen twice runs once."""
    windows = {v: rebuild_window(touched[0], touched[-1]) for v, touched in plan.days.items()}
    return [
        dg.RunRequest(
            run_key=f"landing:{run.shard}:{run.digest}",
            run_config=vehicle_filter_config(run.vehicles),
            tags={
                **partition_range_tags(run.shard, run.first, run.last),
                "ev_energy/trigger": "landing_sensor",
                "ev_energy/vehicles": str(len(run.vehicles)),
                "ev_energy/files": str(sum(len(plan.changed[v]) for v in run.vehicles)),
            },
        )
        for run in shard_runs(windows, plan.changed)
    ]


@dg.sensor(
    name="landing_files",
    job=vehicle_days_job,
    minimum_interval_seconds=60,
    default_status=dg.DefaultSensorStatus.RUNNING,
    description="Watches LANDING/<vehicle_id>/: registers new vehicles (the vehicle registry) and requests "
    "one run per shard for the days that newly arrived or changed files touch, for the vehicles whose "
    "files changed, once each (files "
    "`ev-energy run` already ingested, as recorded under HOME/.state/ingested/, count as seen).",
)
def landing_files(
    context: dg.SensorEvaluationContext, landing: LandingZone, home: Home
) -> dg.SensorResult | dg.SkipReason:
    """New vehicles join the registry; new or changed uploads become shard-day runs for their vehicles."""
    vehicles = landing.vehicle_ids()
    if not vehicles:
        return dg.SkipReason(f"no vehicle folders under {landing.path}")
    registered = set(context.instance.get_dynamic_partitions(vehicle_registry.name))
    plan = plan_landing(
        fingerprint_landing(landing.path, vehicles),
        load_cursor(context.cursor),
        registered,
        days_touched(landing.path, home.layout.root),
        ingested=load_ingested(home.layout.root, vehicles),
    )
    return dg.SensorResult(
        run_requests=run_requests_for(plan),
        cursor=json.dumps(plan.cursor, sort_keys=True),
        dynamic_partitions_requests=(
            [vehicle_registry.build_add_request(plan.new_vehicles)] if plan.new_vehicles else []
        ),
    )


@dg.run_status_sensor(
    name="models_after_vehicle_days",
    run_status=dg.DagsterRunStatus.SUCCESS,
    monitored_jobs=[vehicle_days_job],
    request_job=models_job,
    default_status=dg.DefaultSensorStatus.RUNNING,
    description="After a vehicle-day run succeeds, refit the models (unchanged fits are reused).",
)
def models_after_vehicle_days(context: dg.RunStatusSensorContext) -> dg.RunRequest:
    """One models run per successful vehicle-days run."""
    return dg.RunRequest(run_key=f"models-after:{context.dagster_run.run_id}")
