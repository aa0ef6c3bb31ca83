"""Run the whole pipeline in-process through Dagster: the same jobs the UI and the daemon run.

Vehicles found under the landing zone are registered as dynamic partitions; each vehicle's days
are materialized in one run over a partition range (asset bodies take many partition keys at once),
then the model stage runs once over the warehouse. ``ev-energy run`` calls :func:`run_pipeline`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import dagster as dg
from rich.console import Console

from assets.definitions import build_definitions
from assets.jobs import MODELS_JOB, VEHICLE_DAYS_JOB
from assets.partitions import VEHICLE, daily_partitions, partition_range_tags
from pipelines import settings
from pipelines.landing import days_with_data
from pipelines.layout import HomeLayout
from pipelines.models.stage import print_coefficient_tables

console = Console(stderr=False, highlight=False, soft_wrap=True)


@dataclass
class RunOutcome:
    """What ``ev-energy run`` did: whether every run succeeded, their ids, how much, how long."""

    success: bool
    runs: list[str] = field(default_factory=list)
    vehicle_days: int = 0
    seconds: float = 0.0


def instance_for_run() -> dg.DagsterInstance:
    """The instance under DAGSTER_HOME when set (runs then show in the UI), else an ephemeral one."""
    return dg.DagsterInstance.get() if os.environ.get("DAGSTER_HOME") else dg.DagsterInstance.ephemeral()


def run_pipeline(
    landing: Path,
    home: Path,
    vehicles: list[str] | None = None,
    start: date | None = None,
    end: date | None = None,
    instance: dg.DagsterInstance | None = None,
) -> RunOutcome:
    """Materialize every stage for every vehicle-day found (optionally some vehicles, one range)."""
    landing, home = landing.resolve(), home.resolve()
    if not landing.is_dir():
        raise NotADirectoryError(f"landing zone {landing} does not exist")
    if home.exists() and not home.is_dir():
        raise NotADirectoryError(f"--home {home} is a file, not a folder")
    home.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    defs = build_definitions(landing, home)
    instance = instance or instance_for_run()
    days = days_with_data(landing, home, vehicles)
    if not days:
        raise FileNotFoundError(f"no vehicle folders under {landing} (expected LANDING/<vehicle_id>/)")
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
    _print_summary(HomeLayout(home), outcome)
    return outcome


def _log_config() -> dict:
    """Dagster's console log level for in-process runs (``EV_ENERGY_LOG_LEVEL``)."""
    return {"loggers": {"console": {"config": {"log_level": settings.log_level()}}}}


def _check_within_partitions(days: dict[str, list[date]]) -> None:
    first_allowed = daily_partitions.start.date()
    early = {v: d[0] for v, d in days.items() if d and d[0] < first_allowed}
    if early:
        detail = ", ".join(f"{v} from {d}" for v, d in sorted(early.items()))
        raise ValueError(
            f"data starts before the first daily partition ({first_allowed}): {detail}; "
            "set EV_ENERGY_START_DATE=YYYY-MM-DD to an earlier day"
        )


def _print_summary(layout: HomeLayout, outcome: RunOutcome) -> None:
    print_coefficient_tables(layout.warehouse, console)
    status = "[green]succeeded[/green]" if outcome.success else "[red]FAILED (see the log above)[/red]"
    console.print(
        f"\nPipeline {status} in {outcome.seconds:.0f} s over {outcome.vehicle_days} vehicle-days "
        f"({len(outcome.runs)} runs).\n"
        f"  warehouse: {layout.warehouse}  (duckdb {layout.warehouse} -readonly)\n"
        f"  lake:      {layout.lake.root}\n"
        f"  published: {layout.published_dir}"
    )
