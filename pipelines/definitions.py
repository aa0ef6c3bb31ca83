"""The ev-energy code location: every asset, check, job, schedule, sensor and resource.

``dagster dev -w workspace.yaml`` loads ``defs`` from here; ``ev-energy run`` calls
``build_definitions`` with explicit paths and executes the same jobs in-process.
"""

from __future__ import annotations

from pathlib import Path

import dagster as dg

from assets.landing import raw_dumps, vehicles_uploading
from assets.models import MODEL_ASSETS
from assets.telemetry import telemetry_1hz
from assets.trips import segments, trips
from pipelines.execution import executor_from_env
from pipelines.partitions import vehicle_day_partitions
from pipelines.resources import build_resources
from pipelines.schedules import build_daily_schedule
from pipelines.sensors import build_landing_sensor, build_models_after_sensor

VEHICLE_DAYS_JOB = "vehicle_days"
MODELS_JOB = "models"
FRESHNESS_JOB = "vehicle_freshness"

vehicle_days_job = dg.define_asset_job(
    VEHICLE_DAYS_JOB,
    selection=dg.AssetSelection.assets(telemetry_1hz, trips, segments),
    partitions_def=vehicle_day_partitions,
    description="Raw dumps → telemetry_1hz → trips → segments for a set of vehicle-days (one or many per run).",
)

models_job = dg.define_asset_job(
    MODELS_JOB,
    selection=dg.AssetSelection.assets(*MODEL_ASSETS),
    description="Screening, per-year fits, published coefficient tables, predictions and the report.",
)

freshness_job = dg.define_asset_job(
    FRESHNESS_JOB,
    selection=dg.AssetSelection.checks(vehicles_uploading),
    description="Checks that every vehicle is still uploading.",
)

freshness_schedule = dg.ScheduleDefinition(
    name="hourly_vehicle_freshness",
    job=freshness_job,
    cron_schedule="15 * * * *",
    default_status=dg.DefaultScheduleStatus.RUNNING,
    description="Every hour: flag vehicles that stopped uploading.",
)


def build_definitions(landing: Path | None = None, home: Path | None = None) -> dg.Definitions:
    """The definitions, with resources on the given paths (default: from the environment)."""
    return dg.Definitions(
        assets=[raw_dumps, telemetry_1hz, trips, segments, *MODEL_ASSETS],
        asset_checks=[vehicles_uploading],
        jobs=[vehicle_days_job, models_job, freshness_job],
        schedules=[build_daily_schedule(vehicle_days_job), freshness_schedule],
        sensors=[
            build_landing_sensor(vehicle_days_job),
            build_models_after_sensor(vehicle_days_job, models_job),
        ],
        resources=build_resources(landing, home),
        executor=executor_from_env(),
    )


defs = build_definitions()
