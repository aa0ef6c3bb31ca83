"""Sensors: new files in the landing zone become runs; finished vehicle-day runs trigger the models.

The landing sensor's cursor remembers every file it has seen (size and modification time), so a
file is processed once; a changed file (a re-upload) is processed again. Run keys are derived from
the files' fingerprints, so a sensor tick evaluated twice never launches a run twice.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import date, timedelta
from pathlib import Path

import dagster as dg

from pipelines import settings
from pipelines.partitions import partition_range_tags, vehicle_partitions
from pipelines.resources import Lake, LandingZone

Fingerprints = dict[str, dict[str, str]]  # vehicle -> file (relative) -> "size:mtime_ns"


@dataclass(frozen=True)
class LandingPlan:
    """What one sensor tick should do."""

    new_vehicles: list[str]
    changed: dict[str, dict[str, str]]  # vehicle -> changed files with their fingerprints
    days: dict[str, list[date]]  # vehicle -> local days those files touch
    cursor: Fingerprints


def fingerprint_landing(root: Path, vehicles: list[str]) -> Fingerprints:
    """Size and mtime of every file under each vehicle folder (hidden files and vehicle.toml aside)."""
    out: Fingerprints = {}
    for vehicle_id in vehicles:
        folder = root / vehicle_id
        files = {}
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.name.startswith(".") and path.name != "vehicle.toml":
                stat = path.stat()
                files[str(path.relative_to(folder))] = f"{stat.st_size}:{stat.st_mtime_ns}"
        out[vehicle_id] = files
    return out


def plan_landing(
    current: Fingerprints,
    previous: Fingerprints,
    registered: set[str],
    days_of: Callable[[str, list[str]], list[date]],
) -> LandingPlan:
    """Compare the landing zone with the cursor: new vehicles, new or changed files, the days they touch."""
    changed = {}
    days = {}
    for vehicle_id, files in current.items():
        seen = previous.get(vehicle_id, {})
        fresh = {name: fp for name, fp in files.items() if seen.get(name) != fp}
        if fresh:
            touched = sorted(set(days_of(vehicle_id, sorted(fresh))))
            if touched:
                changed[vehicle_id] = fresh
                days[vehicle_id] = touched
    new_vehicles = sorted(v for v in current if v not in registered)
    return LandingPlan(new_vehicles, changed, days, current)


def run_requests_for(plan: LandingPlan) -> list[dg.RunRequest]:
    """One run per vehicle over the days its new files touch, and the day before (one run, many partitions)."""
    requests = []
    for vehicle_id, touched in sorted(plan.days.items()):
        # The day before the first new day is rebuilt too: its last trip may continue into that day.
        first = max(touched[0] - timedelta(days=1), settings.partitions_start_date())
        digest = hashlib.sha256(json.dumps(plan.changed[vehicle_id], sort_keys=True).encode()).hexdigest()[
            :16
        ]
        requests.append(
            dg.RunRequest(
                run_key=f"landing:{vehicle_id}:{digest}",
                tags={
                    **partition_range_tags(vehicle_id, first, touched[-1]),
                    "ev_energy/trigger": "landing_sensor",
                    "ev_energy/files": str(len(plan.changed[vehicle_id])),
                },
            )
        )
    return requests


def landing_days_of(landing: LandingZone, lake: Lake) -> Callable[[str, list[str]], list[date]]:
    """The local days each vehicle's named files hold data for, through the ingest file index."""

    def days_of(vehicle_id: str, files: list[str]) -> list[date]:
        from pipelines.ingest import read_vehicle_config
        from pipelines.ingest.discover import build_index, local_days

        vehicle_dir = landing.vehicle_dir(vehicle_id)
        config = read_vehicle_config(vehicle_dir)
        index = build_index(vehicle_dir, config, lake.state_dir / "file_index" / f"{vehicle_id}.json")
        wanted = set(files)
        days: set[date] = set()
        # Side files (GPS) count too: a late NMEA upload changes the day's telemetry.
        for entry in index:
            if entry.name in wanted and entry.start_us is not None and entry.end_us is not None:
                days.update(local_days(entry.start_us, entry.end_us, config.tz))
        return sorted(days)

    return days_of


def _load_cursor(raw: str | None) -> Fingerprints:
    if not raw:
        return {}
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        return {}
    return value if isinstance(value, Mapping) else {}


def build_landing_sensor(job: dg.UnresolvedAssetJobDefinition) -> dg.SensorDefinition:
    @dg.sensor(
        name="landing_files",
        job=job,
        minimum_interval_seconds=60,
        default_status=dg.DefaultSensorStatus.RUNNING,
        description="Watches LANDING/<vehicle_id>/: registers new vehicles as partitions and requests one "
        "run per vehicle for the days that newly arrived or changed files touch, once each.",
    )
    def landing_files(
        context: dg.SensorEvaluationContext, landing: LandingZone, lake: Lake
    ) -> dg.SensorResult | dg.SkipReason:
        vehicles = landing.vehicle_ids()
        if not vehicles:
            return dg.SkipReason(f"no vehicle folders under {landing.path}")
        registered = set(context.instance.get_dynamic_partitions(vehicle_partitions.name))
        plan = plan_landing(
            fingerprint_landing(landing.path, vehicles),
            _load_cursor(context.cursor),
            registered,
            landing_days_of(landing, lake),
        )
        return dg.SensorResult(
            run_requests=run_requests_for(plan),
            cursor=json.dumps(plan.cursor, sort_keys=True),
            dynamic_partitions_requests=(
                [vehicle_partitions.build_add_request(plan.new_vehicles)] if plan.new_vehicles else []
            ),
        )

    return landing_files


def build_models_after_sensor(
    watched: dg.UnresolvedAssetJobDefinition, models: dg.UnresolvedAssetJobDefinition
) -> dg.SensorDefinition:
    @dg.run_status_sensor(
        name="models_after_vehicle_days",
        run_status=dg.DagsterRunStatus.SUCCESS,
        monitored_jobs=[watched],
        request_job=models,
        default_status=dg.DefaultSensorStatus.RUNNING,
        description="After a vehicle-day run succeeds, refit the models (unchanged fits are reused).",
    )
    def models_after_vehicle_days(context: dg.RunStatusSensorContext) -> dg.RunRequest:
        return dg.RunRequest(run_key=f"models-after:{context.dagster_run.run_id}")

    return models_after_vehicle_days
