"""Run the whole pipeline in-process through Dagster: the same jobs the UI and the daemon run.

Vehicles found under the landing zone are registered as dynamic partitions; each vehicle's days
are materialized in one run over a partition range (asset bodies take many partition keys at once),
then the model stage runs once over the warehouse.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import dagster as dg
from rich.console import Console

from pipelines.partitions import VEHICLE, partition_range_tags

console = Console(stderr=False, highlight=False, soft_wrap=True)


@dataclass
class RunOutcome:
    success: bool
    runs: list[str] = field(default_factory=list)
    vehicle_days: int = 0
    seconds: float = 0.0


def instance_for_run() -> dg.DagsterInstance:
    """The instance under DAGSTER_HOME when set (runs then show in the UI), else an ephemeral one."""
    return dg.DagsterInstance.get() if os.environ.get("DAGSTER_HOME") else dg.DagsterInstance.ephemeral()


def discover(landing: Path, home: Path, vehicles: list[str] | None) -> dict[str, list[date]]:
    """The local days with data, per vehicle folder of the landing zone."""
    from pipelines.ingest import discover_days, read_vehicle_config
    from pipelines.resources import Lake, LandingZone

    zone = LandingZone(root=str(landing))
    lake = Lake(home=str(home))
    found = zone.vehicle_ids()
    if vehicles:
        missing = sorted(set(vehicles) - set(found))
        if missing:
            raise FileNotFoundError(f"no vehicle folder {', '.join(missing)} under {landing}")
        found = [v for v in found if v in vehicles]
    days = {}
    for vehicle_id in found:
        vehicle_dir = zone.vehicle_dir(vehicle_id)
        config = read_vehicle_config(vehicle_dir)
        index = lake.state_dir / "file_index" / f"{vehicle_id}.json"
        days[vehicle_id] = sorted(discover_days(vehicle_dir, config, index_path=index))
    return days


def run_pipeline(
    landing: Path,
    home: Path,
    vehicles: list[str] | None = None,
    start: date | None = None,
    end: date | None = None,
    instance: dg.DagsterInstance | None = None,
) -> RunOutcome:
    """Materialize every stage for every vehicle-day found (optionally one vehicle, one range)."""
    from pipelines.definitions import MODELS_JOB, VEHICLE_DAYS_JOB, build_definitions

    landing, home = landing.resolve(), home.resolve()
    if not landing.is_dir():
        raise NotADirectoryError(f"landing zone {landing} does not exist")
    if home.exists() and not home.is_dir():
        raise NotADirectoryError(f"--home {home} is a file, not a folder")
    home.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    defs = build_definitions(landing, home)
    instance = instance or instance_for_run()
    days = discover(landing, home, vehicles)
    if not days:
        raise FileNotFoundError(f"no vehicle folders under {landing} (expected LANDING/<vehicle_id>/)")
    _check_within_partitions(days)
    instance.add_dynamic_partitions(VEHICLE, list(days))

    outcome = RunOutcome(success=True)
    job = defs.resolve_job_def(VEHICLE_DAYS_JOB)
    for vehicle_id, vehicle_days in days.items():
        if not vehicle_days and not (start and end):
            console.print(f"[yellow]{vehicle_id}: no data found, skipped[/yellow]")
            continue
        # An explicit range is rebuilt whole: days without data are real, empty partitions, and
        # rebuilding them clears what a deleted upload left behind.
        first, last = (start or vehicle_days[0]), (end or vehicle_days[-1])
        if last < first:
            console.print(f"[yellow]{vehicle_id}: nothing between {first} and {last}, skipped[/yellow]")
            continue
        with_data = sum(first <= d <= last for d in vehicle_days)
        console.print(f"{vehicle_id}: {first} to {last}, {with_data} days with data")
        result = job.execute_in_process(
            instance=instance,
            tags=partition_range_tags(vehicle_id, first, last),
            run_config=_log_config(),
            raise_on_error=False,
        )
        outcome.runs.append(result.run_id)
        outcome.vehicle_days += (last - first).days + 1
        outcome.success &= result.success
        if not result.success:
            console.print(f"[red]{vehicle_id}: run {result.run_id} failed[/red]")

    result = defs.resolve_job_def(MODELS_JOB).execute_in_process(
        instance=instance, run_config=_log_config(), raise_on_error=False
    )
    outcome.runs.append(result.run_id)
    outcome.success &= result.success
    outcome.seconds = time.perf_counter() - started
    _print_summary(home, outcome)
    return outcome


def _log_config() -> dict:
    """Dagster's console log level for in-process runs: ``EV_ENERGY_LOG_LEVEL`` (default WARNING)."""
    level = os.environ.get("EV_ENERGY_LOG_LEVEL", "WARNING").upper()
    return {"loggers": {"console": {"config": {"log_level": level}}}}


def _check_within_partitions(days: dict[str, list[date]]) -> None:
    from pipelines.partitions import daily_partitions

    first_allowed = daily_partitions.start.date()
    early = {v: d[0] for v, d in days.items() if d and d[0] < first_allowed}
    if early:
        detail = ", ".join(f"{v} from {d}" for v, d in sorted(early.items()))
        raise ValueError(
            f"data starts before the first daily partition ({first_allowed}): {detail}; "
            "set EV_ENERGY_START_DATE=YYYY-MM-DD (or unset it to start at the first day in the data)"
        )


def _print_summary(home: Path, outcome: RunOutcome) -> None:
    from pipelines.publish import print_coefficient_tables

    print_coefficient_tables(home / "warehouse.duckdb", console)
    status = "[green]succeeded[/green]" if outcome.success else "[red]FAILED (see the log above)[/red]"
    console.print(
        f"\nPipeline {status} in {outcome.seconds:.0f} s over {outcome.vehicle_days} vehicle-days "
        f"({len(outcome.runs)} runs).\n"
        f"  warehouse: {home / 'warehouse.duckdb'}  (duckdb {home / 'warehouse.duckdb'} -readonly)\n"
        f"  lake:      {home / 'lake'}\n"
        f"  published: {home / 'published'}"
    )
