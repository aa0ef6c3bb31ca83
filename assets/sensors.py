"""The sensors: new files in the landing zone become runs; finished vehicle-day runs trigger the models.

What changed and which days it touches is decided in ``pipelines.landing``; this module turns that
plan into run requests and dynamic-partition requests.
"""

import json

import dagster as dg

from assets.jobs import models_job, vehicle_days_job
from assets.partitions import partition_range_tags, vehicle_partitions
from assets.resources import Home, LandingZone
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
    """One run per vehicle over the days its new files touch, and the day before (one run, many partitions)."""
    requests = []
    for vehicle_id, touched in sorted(plan.days.items()):
        first, last = rebuild_window(touched[0], touched[-1])
        requests.append(
            dg.RunRequest(
                run_key=f"landing:{vehicle_id}:{plan.files_digest(vehicle_id)}",
                tags={
                    **partition_range_tags(vehicle_id, first, last),
                    "ev_energy/trigger": "landing_sensor",
                    "ev_energy/files": str(len(plan.changed[vehicle_id])),
                },
            )
        )
    return requests


@dg.sensor(
    name="landing_files",
    job=vehicle_days_job,
    minimum_interval_seconds=60,
    default_status=dg.DefaultSensorStatus.RUNNING,
    description="Watches LANDING/<vehicle_id>/: registers new vehicles as partitions and requests one "
    "run per vehicle for the days that newly arrived or changed files touch, once each (files "
    "`ev-energy run` already ingested, as recorded under HOME/.state/ingested/, count as seen).",
)
def landing_files(
    context: dg.SensorEvaluationContext, landing: LandingZone, home: Home
) -> dg.SensorResult | dg.SkipReason:
    """New vehicles become partitions; new or changed uploads become one run per vehicle."""
    vehicles = landing.vehicle_ids()
    if not vehicles:
        return dg.SkipReason(f"no vehicle folders under {landing.path}")
    registered = set(context.instance.get_dynamic_partitions(vehicle_partitions.name))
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
            [vehicle_partitions.build_add_request(plan.new_vehicles)] if plan.new_vehicles else []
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
