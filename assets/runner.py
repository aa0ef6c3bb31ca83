"""Run the whole pipeline in-process through Dagster: the same jobs the UI and the daemon run.

Vehicles found under the landing zone join the vehicle registry; the vehicles of each shard are
materialized in one run over a range of shard-days (asset bodies take many partition keys at once)
with those vehicles in the run's vehicle filter, then the model stage runs once over the warehouse.
``ev-energy run --vehicle V --start A --end B`` is one run over ``A|shard(V)``..``B|shard(V)`` for V
alone. ``ev-energy run`` calls :func:`run_pipeline`.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import uuid
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from datetime import UTC, date, datetime, timedelta
from pathlib import Path
from typing import IO

import dagster as dg
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn

from assets.definitions import build_definitions
from assets.event_log import open_instance
from assets.jobs import MODELS_JOB, VEHICLE_DAYS_JOB
from assets.partitions import VEHICLE, shard_backfill
from pipelines import settings
from pipelines.fleet import select_vehicle_days, shard_runs
from pipelines.landing import (
    LandingDays,
    days_with_data,
    fingerprint_landing,
    ingested_files,
    record_ingested,
)
from pipelines.layout import HomeLayout
from pipelines.models.names import MODEL_OUTPUTS
from pipelines.models.stage import print_coefficient_tables
from pipelines.objectstore import ObjectPath
from pipelines.runlog import RunSummary, compact_tables
from pipelines.storage import HeldSqliteFiles, process_alive

console = Console(stderr=False, highlight=False, soft_wrap=True)

# The progress bars: which asset's materializations advance which bar. The ingest bar follows the
# vehicle-days the telemetry stage stages and writes (IngestWatch), so it moves during the step.
INGEST, TRIPS, MODELS = "ingest", "trips", "models"
BAR_OF_ASSET = {
    "telemetry_1hz": INGEST,
    "segments": TRIPS,
    **{k: MODELS for k in MODEL_OUTPUTS},
    "report": MODELS,
}
BAR_LABELS = {INGEST: "vehicle-days ingested", TRIPS: "trips built (vehicle-days)", MODELS: "models fitted"}
# What the UI shows of a command-line run: an observation of the report asset, and tags on the models run.
SUMMARY_ASSET = "report"
SUMMARY_TAG = "ev_energy/summary"
LOG_TAG = "ev_energy/log"
# Which process runs an in-process run: a later `ev-energy run` on the same host can tell it died.
PROCESS_TAG = "ev_energy/process"
UNFINISHED = [dg.DagsterRunStatus.STARTING, dg.DagsterRunStatus.STARTED, dg.DagsterRunStatus.CANCELING]


@dataclass
class RunOutcome:
    """What ``ev-energy run`` did: whether every stage ran, their ids, how much, how long, the summary."""

    success: bool
    runs: list[str] = field(default_factory=list)
    vehicle_days: int = 0
    seconds: float = 0.0
    summary: RunSummary | None = None


def instance_for_run(home: Path) -> dg.DagsterInstance:
    """The instance the UI opens: ``DAGSTER_HOME``, else ``HOME/.dagster`` (seeded from deploy/dagster.yaml)."""
    return open_instance(settings.prepare_dagster_home(home))


class RunWatcher:
    """Follows the events of the in-process runs: progress bars, the full log file, the summary's facts."""

    def __init__(self, summary: RunSummary, progress: Progress, log: IO[str]) -> None:
        self.summary = summary
        self.progress = progress
        self.log = log
        self.bars: dict[str, TaskID] = {}
        self.seen_data: set[tuple[str, str]] = set()  # (run, asset) whose metadata was counted
        self.blocked: set[str] = set()  # runs stopped by the blocking expectations check
        self.failed: set[str] = set()  # runs with a failed stage (their messages are in the summary)

    def add_bar(self, name: str, total: int) -> None:
        self.bars[name] = self.progress.add_task(BAR_LABELS[name], total=total)

    def __call__(self, entry: dg.EventLogEntry) -> None:
        self._write(entry)
        event = entry.dagster_event
        if event is None:
            if entry.level >= logging.ERROR:
                self.summary.add_error(entry.user_message)
            elif entry.level >= logging.WARNING:
                self.summary.add_warning(entry.user_message)
            return
        if event.event_type == dg.DagsterEventType.ASSET_MATERIALIZATION:
            materialization = event.step_materialization_data.materialization
            asset = materialization.asset_key.to_user_string()
            if asset in BAR_OF_ASSET:
                self.progress.advance(self.bars[BAR_OF_ASSET[asset]])
            if asset == "telemetry_1hz" and (entry.run_id, asset) not in self.seen_data:
                # Every partition's event carries the run's metadata: count it once per run.
                self.seen_data.add((entry.run_id, asset))
                value = materialization.metadata.get("partitions_with_data")
                self.summary.days_with_data += int(getattr(value, "value", 0) or 0)
        elif event.event_type == dg.DagsterEventType.STEP_FAILURE:
            error = event.step_failure_data.error
            if error is not None and error.cls_name == "DagsterAssetCheckFailedError":
                # The blocking expectations check failed: every day of the run was quarantined, which is
                # data (the summary lists the days), not a failed stage.
                self.blocked.add(entry.run_id)
                return
            # Dagster wraps the asset's own exception: the innermost cause says what went wrong.
            while error is not None and error.cause is not None:
                error = error.cause
            message = error.message.strip().splitlines()[0] if error else "failed"
            self.failed.add(entry.run_id)
            self.summary.failures.append(f"{event.step_key} (run {entry.run_id[:8]}): {message}")

    def _write(self, entry: dg.EventLogEntry) -> None:
        stamp = datetime.fromtimestamp(entry.timestamp, UTC).strftime("%Y-%m-%d %H:%M:%S")
        level = logging.getLevelName(entry.level)
        what = entry.dagster_event.event_type_value if entry.dagster_event else "LOG"
        where = f"{entry.run_id[:8]} {entry.step_key or '-'}"
        text = entry.message if entry.dagster_event else entry.user_message
        self.log.write(f"{stamp} {level:<8} {where} {what}: {text}\n")


class IngestWatch:
    """Moves the ingest bar while a shard's telemetry step runs: counts the vehicle-days this process
    staged since the run's start (``HOME/.build/lake-staging``, one report file each, with data or not) plus those
    whose shard-day reports object is newer than the start (the staged ones are removed once written)."""

    def __init__(
        self, progress: Progress, task: TaskID, reports: Counter[Path | ObjectPath], staging: Path
    ) -> None:
        self.progress, self.task, self.reports, self.staging = progress, task, reports, staging
        self.base = progress.tasks[task].completed if task in progress.task_ids else 0
        self.since = time.time() - 1
        self.best = 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._loop, daemon=True)

    def _newer(self, path: Path | ObjectPath) -> bool:
        with suppress(OSError):
            return path.stat().st_mtime >= self.since
        return False

    def count(self) -> int:
        done = sum(n for path, n in self.reports.items() if self._newer(path))
        # This process's staging only (the steps run in-process: pipelines.storage.staging_dir names
        # its folder by pid), not another run's on the same HOME.
        try:
            staged = sum(self._newer(p) for p in self.staging.glob(f"{os.getpid()}.*/*/*/*.json"))
        except OSError:  # a staged folder went while we walked it: written, so counted next tick
            return self.best
        # Monotone and capped: a shard-day is briefly both staged and written while its folder goes.
        self.best = max(self.best, min(done + staged, sum(self.reports.values())))
        return self.best

    def _loop(self) -> None:
        while not self.stop.wait(1.0):
            self.progress.update(self.task, completed=self.base + self.count())

    def __enter__(self) -> IngestWatch:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join()
        self.progress.update(self.task, completed=self.base + self.count())


@contextmanager
def _progress(verbose: bool) -> Iterator[Progress]:
    """The bars; with --verbose, Dagster's stream goes to the console too, so the bars stay out of its way."""
    columns = [TextColumn("{task.description:<28}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn()]
    with Progress(*columns, console=console, disable=verbose, transient=False) as progress:
        yield progress


def run_pipeline(
    landing: Path,
    home: Path,
    vehicles: list[str] | None = None,
    start: date | None = None,
    end: date | None = None,
    instance: dg.DagsterInstance | None = None,
    verbose: bool = False,
    full_tables: bool = False,
) -> RunOutcome:
    """Materialize every stage for every vehicle-day found (optionally some vehicles, one range)."""
    landing, home = landing.resolve(), home.resolve()
    if not landing.is_dir():
        raise NotADirectoryError(f"landing zone {landing} does not exist")
    if home.exists() and not home.is_dir():
        raise NotADirectoryError(f"--home {home} is a file, not a folder")
    home.mkdir(parents=True, exist_ok=True)
    days = days_with_data(landing, home, vehicles)
    if not days and not days.refused:
        raise FileNotFoundError(f"no vehicle folders under {landing} (expected LANDING/<vehicle_id>/)")
    if instance is None:
        with instance_for_run(home) as own:
            return _run_all(landing, home, days, start, end, own, verbose, full_tables)
    return _run_all(landing, home, days, start, end, instance, verbose, full_tables)


def _run_all(
    landing: Path,
    home: Path,
    days: LandingDays,
    start: date | None,
    end: date | None,
    instance: dg.DagsterInstance,
    verbose: bool,
    full_tables: bool,
) -> RunOutcome:
    started = time.perf_counter()
    layout = HomeLayout(home)
    name = datetime.now(UTC).strftime("run-%Y%m%dT%H%M%SZ")
    log_path = layout.run_log(name)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    summary = RunSummary(name=name, log_path=log_path)
    # What the landing index left out (folders, days before the first partition, files it could not
    # date), named in the summary beside what ingest refuses. Ingest builds only days with data, so a
    # file the index refused is read by no stage: counted here or nowhere (an empty upload was once
    # a quarantined day; now it is this line).
    summary.refused += [r.summary_line() for r in days.refused]
    defs = build_definitions(landing, home)
    for run_id in release_dead_runs(instance):
        console.print(
            f"[yellow]run {run_id[:8]}: its process died; marked failed, its warehouse slot freed[/yellow]"
        )
    instance.add_dynamic_partitions(VEHICLE, list(days))
    # Fingerprints before the runs: a file re-uploaded while they run no longer matches, so the
    # sensor picks it up again.
    before = fingerprint_landing(landing, list(days))

    spans = {}
    for vehicle_id, vehicle_days in days.items():
        if not vehicle_days and not (start and end):
            console.print(f"[yellow]{vehicle_id}: no data found, skipped[/yellow]")
            continue
        # An explicit range is rebuilt whole: a day in it without data now but processed before is
        # rebuilt empty, which clears what a deleted upload left behind.
        first, last = (start or vehicle_days[0]), (end or vehicle_days[-1])
        if last < first:
            console.print(f"[yellow]{vehicle_id}: nothing between {first} and {last}, skipped[/yellow]")
            continue
        spans[vehicle_id] = (first, last)
    summary.vehicles = list(spans)
    # The sensor's plan: a run per shard over its vehicles' overlapping spans, so a fleet pays a run's
    # fixed cost per shard, not per vehicle (the model stage reads trips in key order, whatever the runs').
    plan = shard_runs(spans)

    # Line-buffered: the log of a run that was killed shows how far it got.
    with (
        open(log_path, "w", encoding="utf-8", buffering=1) as log,
        _progress(verbose) as progress,
        HeldSqliteFiles() as held,
    ):
        log.write(f"ev-energy run {name}: landing {landing}, home {home}\n")
        log.writelines(f"refused: {r}\n" for r in days.refused)  # whole, however many the summary shows
        watcher = RunWatcher(summary, progress, log)
        selections = {
            run.shard: select_vehicle_days(
                landing,
                home,
                {run.shard: [run.first + timedelta(days=i) for i in range((run.last - run.first).days + 1)]},
                run.vehicles,
            )
            for run in plan
        }
        watcher.add_bar(INGEST, sum(s.pairs for s in selections.values()))
        watcher.add_bar(TRIPS, sum((run.last - run.first).days + 1 for run in plan))
        watcher.add_bar(MODELS, len(MODEL_OUTPUTS) + 1)
        job = defs.resolve_job_def(VEHICLE_DAYS_JOB)
        for run in plan:
            first, last, members = run.first, run.last, run.vehicles
            log.write(f"shard {run.shard}: {first} to {last}, vehicles {', '.join(members)}\n")
            reports = Counter(
                layout.lake.reports(vehicle_id, day)
                for vehicle_id, vehicle_days in selections[run.shard].days.items()
                for day in vehicle_days
            )
            tags, config = shard_backfill(run.shard, first, last, members)
            with IngestWatch(progress, watcher.bars[INGEST], reports, layout.lake_staging):
                result = _execute(job, instance, watcher, verbose, tags, config, held)
            summary.vehicle_days += (last - first).days + 1
            # Recorded when every stage ran, also when all the days were quarantined (the blocking
            # check stops the run, but the files were read and judged): the sensor need not redo them.
            if result.run_id not in watcher.failed:
                for vehicle_id in members:
                    record_ingested(
                        home,
                        vehicle_id,
                        ingested_files(landing, home, vehicle_id, before[vehicle_id], first, last),
                    )
        models = _execute(defs.resolve_job_def(MODELS_JOB), instance, watcher, verbose, {}, {}, held)
        summary.seconds = time.perf_counter() - started
        summary.add_quarantine(layout.lake.root)
        log.write("\n".join(["", *summary.lines(), ""]))
    _record_in_ui(instance, summary, models.run_id)

    console.print("\n".join(["", *summary.lines()]))
    console.print(
        f"  warehouse:        {layout.warehouse}  (duckdb {layout.warehouse} -readonly)\n"
        f"  published:        {layout.published_dir}\n"
        f"  Dagster instance: {'(ephemeral)' if instance.is_ephemeral else instance.root_directory}\n"
    )
    if full_tables:
        print_coefficient_tables(layout.warehouse, console)
    else:
        console.print("\n".join(compact_tables(layout.warehouse)))
    return RunOutcome(
        success=summary.success,
        runs=summary.runs,
        vehicle_days=summary.vehicle_days,
        seconds=summary.seconds,
        summary=summary,
    )


def process_tag() -> str:
    """``<host>:<pid>`` of this process, the value of :data:`PROCESS_TAG`."""
    return f"{socket.gethostname()}:{os.getpid()}"


def release_dead_runs(instance: dg.DagsterInstance) -> list[str]:
    """Mark failed the unfinished runs whose `ev-energy run` process on this host is gone; their ids.

    A run killed mid-step (SIGKILL, OOM, a closed laptop) stays STARTED in the instance and keeps the
    ``warehouse`` pool's one concurrency slot, so every later run would wait for it forever. In-process
    runs have no daemon to notice (run monitoring watches launched runs only), so the next run does:
    a run tagged with this host and a pid that no longer exists is marked failed and its slots freed.
    Runs of other hosts, and of the daemon's launcher, are left to their own monitoring.
    """
    host = socket.gethostname()
    released = []
    for run in instance.get_runs(filters=dg.RunsFilter(statuses=UNFINISHED)):
        owner = run.tags.get(PROCESS_TAG, "")
        owner_host, _, pid = owner.rpartition(":")
        if owner_host != host or not pid.isdigit() or process_alive(int(pid)):
            continue
        instance.report_run_failed(run, f"the process {owner} of this run died before it finished")
        instance.event_log_storage.free_concurrency_slots_for_run(run.run_id)
        released.append(run.run_id)
    return released


def _execute(
    job: dg.JobDefinition,
    instance: dg.DagsterInstance,
    watcher: RunWatcher,
    verbose: bool,
    tags: dict,
    run_config: dict,
    held: HeldSqliteFiles | None = None,
) -> dg.ExecuteInProcessResult:
    run_id = str(uuid.uuid4())  # known before the run starts, so its events can be followed
    watcher.summary.runs.append(run_id)
    instance.add_event_listener(run_id, watcher)
    if held is not None:
        hold_instance_databases(instance, run_id, held)
    result = job.execute_in_process(
        instance=instance,
        run_id=run_id,
        tags={**tags, PROCESS_TAG: process_tag()},
        run_config={**run_config, **_log_config(verbose)},
        raise_on_error=False,
    )
    if not result.success and run_id not in watcher.failed and run_id not in watcher.blocked:
        watcher.failed.add(run_id)
        watcher.summary.failures.append(f"{job.name} (run {run_id[:8]}): the run failed (see the log)")
    return result


def hold_instance_databases(instance: dg.DagsterInstance, run_id: str, held: HeldSqliteFiles) -> None:
    """Hold open the SQLite files of a local instance that run ``run_id`` writes (:class:`HeldSqliteFiles`):
    the runs, the asset index and the schedules now, the run's own event log once its first event made it.

    An instance on Postgres (or ephemeral) has none; its storage is left as it is.
    """
    if instance.is_ephemeral or not instance.root_directory:
        return
    root = Path(instance.root_directory)
    for path in (
        *(root / "history").glob("*.db"),
        root / "history" / "runs" / "index.db",
        *(root / "schedules").glob("*.db"),
    ):
        held.hold(path)
    shard_path = getattr(instance.event_log_storage, "path_for_shard", None)  # SQLite: one file per run
    if shard_path is not None:
        path = Path(shard_path(run_id))
        instance.add_event_listener(run_id, lambda _entry: held.hold(path))


def _record_in_ui(instance: dg.DagsterInstance, summary: RunSummary, models_run_id: str) -> None:
    """The summary where the UI shows it: an observation of the report asset, and tags on the models run."""
    instance.report_runless_asset_event(
        dg.AssetObservation(
            asset_key=SUMMARY_ASSET,
            description=f"ev-energy run {summary.name}",
            metadata={
                "run_summary": dg.MetadataValue.md(summary.markdown()),
                "vehicles": len(summary.vehicles),
                "vehicle_days_ok": summary.days_ok,
                "days_quarantined": len(summary.quarantined),
                "inputs_refused": len(summary.refused),
                "warnings": sum(summary.warnings.values()),
                "succeeded": summary.success,
                "log": dg.MetadataValue.path(str(summary.log_path)),
            },
        )
    )
    instance.add_run_tags(
        models_run_id,
        {
            SUMMARY_TAG: f"{summary.days_ok} days ok, {len(summary.quarantined)} quarantined, "
            f"{len(summary.refused)} inputs refused, {sum(summary.warnings.values())} warnings",
            LOG_TAG: str(summary.log_path),
        },
    )


def _log_config(verbose: bool) -> dict:
    """Dagster's console stream: ``EV_ENERGY_LOG_LEVEL`` with --verbose, else only what is critical
    (the full stream goes to the run's log file and the instance)."""
    level = settings.log_level() if verbose else "CRITICAL"
    return {"loggers": {"console": {"config": {"log_level": level}}}}
