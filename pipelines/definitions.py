"""The ev-energy code location: every asset, check, job, schedule, sensor and resource.

``dagster dev -w workspace.yaml`` loads ``defs`` from here; ``ev-energy run`` calls
``build_definitions`` with explicit paths and executes the same jobs in-process.
"""

from __future__ import annotations

from pathlib import Path

import dagster as dg

from assets.landing import raw_dumps
from assets.models import MODEL_ASSETS
from assets.telemetry import telemetry_1hz
from assets.trips import segments, trips
from pipelines.partitions import vehicle_day_partitions
from pipelines.resources import build_resources

VEHICLE_DAYS_JOB = "vehicle_days"
MODELS_JOB = "models"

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


def build_definitions(landing: Path | None = None, home: Path | None = None) -> dg.Definitions:
    """The definitions, with resources on the given paths (default: from the environment)."""
    return dg.Definitions(
        assets=[raw_dumps, telemetry_1hz, trips, segments, *MODEL_ASSETS],
        jobs=[vehicle_days_job, models_job],
        resources=build_resources(landing, home),
    )


defs = build_definitions()
