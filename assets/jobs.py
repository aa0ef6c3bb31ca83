"""The jobs: the per-day stages over a set of shard-days, the model stage, and the freshness check."""

import dagster as dg

from assets.landing import vehicles_uploading
from assets.models import model_fits, report
from assets.partitions import shard_day_partitions
from assets.telemetry import telemetry_1hz
from assets.trips import segments, trips

VEHICLE_DAYS_JOB = "vehicle_days"
MODELS_JOB = "models"
FRESHNESS_JOB = "vehicle_freshness"

vehicle_days_job = dg.define_asset_job(
    VEHICLE_DAYS_JOB,
    selection=dg.AssetSelection.assets(telemetry_1hz, trips, segments),
    partitions_def=shard_day_partitions,
    description="Raw dumps → telemetry_1hz → trips → segments over shard-days (one or many per run), "
    "for the vehicles the run config names (none: every vehicle of the shards).",
)

models_job = dg.define_asset_job(
    MODELS_JOB,
    selection=dg.AssetSelection.assets(model_fits, report),
    description="Screening, per-year fits, published coefficient tables, predictions and the report.",
)

freshness_job = dg.define_asset_job(
    FRESHNESS_JOB,
    selection=dg.AssetSelection.checks(vehicles_uploading),
    description="Checks that every vehicle is still uploading.",
)
