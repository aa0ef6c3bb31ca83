"""The ev-energy code location: every asset, check, job, schedule, sensor and resource.

``dagster dev -w workspace.yaml`` loads ``defs`` from here; ``ev-energy run`` (``assets.runner``)
calls ``build_definitions`` with explicit paths and executes the same jobs in-process. This is the
only module that gathers the Dagster layer; the library in ``pipelines`` never imports it.
"""

from __future__ import annotations

from pathlib import Path

import dagster as dg

from assets.execution import executor_from_env
from assets.jobs import freshness_job, models_job, vehicle_days_job
from assets.landing import raw_dumps, vehicles_uploading
from assets.models import model_fits, report
from assets.resources import build_resources
from assets.schedules import daily_vehicle_days, hourly_vehicle_freshness
from assets.sensors import landing_files, models_after_vehicle_days
from assets.telemetry import telemetry_1hz
from assets.trips import segments, trips


def build_definitions(landing: Path | None = None, home: Path | None = None) -> dg.Definitions:
    """The definitions, with resources on the given paths (default: from the environment)."""
    return dg.Definitions(
        assets=[raw_dumps, telemetry_1hz, trips, segments, model_fits, report],
        asset_checks=[vehicles_uploading],
        jobs=[vehicle_days_job, models_job, freshness_job],
        schedules=[daily_vehicle_days, hourly_vehicle_freshness],
        sensors=[landing_files, models_after_vehicle_days],
        resources=build_resources(landing, home),
        executor=executor_from_env(),
    )


defs = build_definitions()
