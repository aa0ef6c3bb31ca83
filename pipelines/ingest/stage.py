"""The telemetry stage: build, validate, store and quarantine many vehicle-days in bounded batches.

A backfill hands the asset hundreds of partitions at once. They are processed in batches (one GX
pass per batch, then written), so memory stays bounded by a batch, not by the whole history.

The days are built in a pool of worker processes (``EV_ENERGY_INGEST_WORKERS``, default the
cores; ``pipelines.workers``, released when the stage is done): a day's build is CPU-bound (inflate,
scan, decode) and independent of the others. Each
worker builds one day at a time with the bounded-memory stream engine, and at most two days per
worker are in flight, so memory stays bounded per worker. The worker stages the day it built on
local disk itself; only its report and issues come back, never its rows. Once every day is built and
the workers are gone, each batch is judged by the GX suite in a process of its own
(``pipelines.quality.gx.own_validation_process``), reading the staged days back: GX and a batch's
frames never enter this process, which goes on through the trips step's workers. A run with few
days builds them here and judges them here (starting processes costs more than it saves).

The lake holds one object per shard-day (``pipelines.ingest.lake``): each built vehicle-day is staged
on local disk, and once every day is built the stage writes each shard-day object it touched once,
replacing only its vehicles' rows, under a per-shard lock (``HOME/.state/locks``) so two runs of one
shard on this host cannot lose each other's vehicles; across hosts the run queue serialises runs of
one shard (``deploy/dagster-postgres.yaml``, docs/deploy.md). The quarantine is updated after the
objects, one object per shard under the same lock.
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

from pipelines import settings
from pipelines.ingest import (
    IngestError,
    IngestIssue,
    VehicleConfig,
    build_index,
    build_telemetry_day,
    read_vehicle_config,
)
from pipelines.ingest.discover import FileEntry
from pipelines.ingest.lake import ShardDayWriter, stage_vehicle_day, staged_table
from pipelines.layout import HomeLayout
from pipelines.quality import quarantine
from pipelines.quality.gx import ExpectationFailure, own_validation_process, submit
from pipelines.quality.telemetry import TelemetryVerdict, judge_partitions
from pipelines.storage import clean_staging, clean_temporaries, file_lock, staging_dir
from pipelines.workers import in_order, release_memory, worker_pool

BATCH_DAYS = 31
POOL_MIN_DAYS = 8  # fewer days are built in this process: starting the workers would cost more
IN_FLIGHT_PER_WORKER = 2  # days submitted ahead per worker: busy while this process writes, bounded
# How long a run waits for another run's write of a shard-day object (or of the quarantine) on this host:
# one object's read-replace-write takes seconds, so a longer wait means a stuck writer.
LAKE_LOCK_TIMEOUT_S = 600.0


@dataclass
class TelemetryStageResult:
    """What one run of the telemetry stage did, for the asset's metadata and its two checks."""

    partitions: int = 0
    with_data: int = 0
    rows: int = 0
    passed: list[tuple[str, date]] = field(default_factory=list)
    quarantined: dict[str, str] = field(default_factory=dict)  # "vehicle|date" -> reason
    failures: dict[str, list[ExpectationFailure]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    refused: dict[str, str] = field(default_factory=dict)  # vehicle -> why none of its days was built
    suite_errors: list[str] = field(default_factory=list)  # table-level failures and raised expectations
    flagged: dict[str, float] = field(default_factory=dict)  # "vehicle|date" -> share of seconds flagged
    # (vehicle, day) -> (rows written, the upload files it was built from): the vehicle_days rows
    built: dict[tuple[str, date], tuple[int, list[str]]] = field(default_factory=dict)

    def add_batch(
        self,
        rows: Mapping[tuple[str, date], int],
        reports: Mapping[tuple[str, date], dict[str, Any]],
        verdict: TelemetryVerdict,
        entries: Iterable[quarantine.QuarantineEntry],
    ) -> None:
        """Count one validated batch: its vehicle-days (rows of each), the suite's verdict and its
        quarantine entries."""
        self.partitions += len(rows)
        self.with_data += sum(n > 0 for n in rows.values())
        self.rows += sum(rows.values())
        self.passed += verdict.passed
        self.suite_errors += [f.describe() for f in verdict.outcome.failures]
        self.flagged.update(
            {f"{v}|{d}": reports[(v, d)]["quality"]["flagged_share"] for (v, d), n in rows.items() if n}
        )
        self.failures.update(verdict.outcome.partition_failures)
        self.built.update({key: (n, list(reports[key].get("files_read") or [])) for key, n in rows.items()})
        for e in entries:
            key = f"{e.vehicle_id}|{e.date}"
            self.quarantined[key] = (
                f"{self.quarantined[key]}; {e.reason}" if key in self.quarantined else e.reason
            )

    @property
    def contract_held(self) -> bool:
        """The blocking check's verdict: the suite could judge every batch.

        A quarantined day is data, not a failure: a run whose only day was quarantined still holds.
        The check fails only when the suite itself could not judge the data (an expectation raised, or
        a table-level expectation such as a contract column failed: a code fault that would quarantine
        every day for one reason), which must stop the trips from being built on it.
        """
        return not self.suite_errors

    def flagged_summary(self, most: int = 10) -> dict[str, Any]:
        """The share of flagged seconds over the run's vehicle-days with data, in a bounded summary:
        how many had any, the largest and mean share, and the ``most`` most flagged days.

        Bounded because Dagster copies a multi-partition materialization's metadata onto every
        partition's event: a share per day there made the event grow with the run (19 KB of the
        two-year backfill's 25.7 KB telemetry event, 727 times). Every day's share stays in its
        ingest report (``quality.flagged_share``).
        """
        shares = sorted(self.flagged.items(), key=lambda kv: (-kv[1], kv[0]))
        values = [share for _, share in shares]
        return {
            "vehicle_days": len(values),
            "with_flagged_seconds": sum(v > 0 for v in values),
            "max_share": max(values, default=0.0),
            "mean_share": sum(values) / len(values) if values else 0.0,
            "most_flagged": {key: share for key, share in shares[:most] if share > 0},
        }

    def failures_markdown(self, max_details: int = 50) -> str:
        """The quarantined partitions with their reasons, then the failed expectations of each."""
        if not self.quarantined:
            return "All partitions met the suite."
        lines = ["| partition | reason |", "|---|---|"]
        lines += [f"| {key} | {reason} |" for key, reason in sorted(self.quarantined.items())]
        details = [
            f"- **{key}**: " + "; ".join(f.describe() for f in failures)
            for key, failures in sorted(self.failures.items())
        ]
        return "\n".join([*lines, "", *details[:max_details]])


@dataclass(frozen=True)
class StagedDay:
    """A vehicle-day built and staged (:func:`build_and_stage`): what the stage needs of it besides its
    rows, which stay on disk."""

    rows: int
    report: dict[str, Any]
    issues: list[IngestIssue]


def build_and_stage(
    vehicle_dir: Path,
    config: VehicleConfig,
    day: date,
    entries: list[FileEntry],
    vehicle_id: str,
    staging: Path,
) -> StagedDay:
    """Build one vehicle-day and stage it for the lake's writer (:func:`stage_vehicle_day`): what a worker
    runs. Only its report and issues go back to the stage's process, not its rows (a 31-day batch of
    them held there, pickled over and then unpickled, stayed in that process's heap)."""
    built = build_telemetry_day(vehicle_dir, config, day, entries=entries)
    stage_vehicle_day(staging, vehicle_id, day, built.table, built.report)
    return StagedDay(built.table.num_rows, built.report, built.issues)


def judge_staged(
    staging: Path,
    keys: list[tuple[str, date]],
    reports: Mapping[tuple[str, date], dict[str, Any]],
    run_id: str | None,
) -> TelemetryVerdict:
    """The suite's verdict on a batch of staged vehicle-days (:func:`judge_partitions` over their rows,
    read back as they were built): what the validation process runs."""
    tables = {(v, d): staged_table(staging, v, d) for v, d in keys}
    return judge_partitions(tables, reports, run_id=run_id)


def _judge(
    elsewhere: bool,
    staging: Path,
    keys: list[tuple[str, date]],
    reports: Mapping[tuple[str, date], dict[str, Any]],
    run_id: str | None,
) -> Callable[[], TelemetryVerdict]:
    """A batch's verdict (call the result): ``elsewhere``, :func:`judge_staged` in the validation
    process; else here, now, where :func:`judge_partitions` sends its frame to a run-wide validation
    process if one is open (which then need not import the ingest code to read the staged days:
    a daily run's telemetry step waited a second for that)."""
    if elsewhere:
        return submit(judge_staged, staging, keys, reports, run_id, what="telemetry_1hz")
    verdict = judge_staged(staging, keys, reports, run_id)
    return lambda: verdict


def _concerns_day(file: str, day: date, report: dict[str, Any]) -> bool:
    """Whether an error is this day's: a file read for it, a file its name dates to it, or the folder."""
    return file in (report.get("files_read") or []) or day.isoformat() in file or file.startswith("(")


def _day_errors(built: StagedDay, day: date) -> list[str]:
    """The build's errors that are this day's own (a stray file's error is every day's, and none's)."""
    return [
        str(i) for i in built.issues if i.severity == "error" and _concerns_day(i.file, day, built.report)
    ]


def _log_issues(
    built: StagedDay, vehicle_id: str, day: date, logged: set[str], log: logging.Logger | Any
) -> list[str]:
    """Log the build's issues not logged yet in this run; returns the warnings' texts.

    A file that belongs to no day in particular (an unreadable README beside the logs) is reported by
    every day's build: it is said once per run (``logged``), not once per day.
    """
    warnings = []
    for issue in built.issues:
        if f"{vehicle_id}:{issue}" in logged:
            continue
        logged.add(f"{vehicle_id}:{issue}")
        text = f"{vehicle_id} {day}: {issue}"
        if issue.severity == "error":
            log.error(text)
        else:
            warnings.append(text)
            log.warning(text)
    return warnings


def _batches(days: list[date], size: int) -> Iterable[list[date]]:
    for i in range(0, len(days), size):
        yield days[i : i + size]


def _built_days(
    pool: ProcessPoolExecutor | None,
    workers: int,
    vehicle_id: str,
    vehicle_dir: Path,
    config: VehicleConfig,
    days: list[date],
    entries: list[FileEntry],
    staging: Path,
) -> Iterator[StagedDay]:
    """The builds of ``days`` in their order, staged; in ``pool`` a bounded window of them runs ahead."""
    tasks = ((build_and_stage, (vehicle_dir, config, day, entries, vehicle_id, staging)) for day in days)
    return in_order(pool, tasks, IN_FLIGHT_PER_WORKER * workers)


@dataclass
class _Batch:
    """One batch of a vehicle's built days, waiting for the suite's verdict."""

    rows: dict[tuple[str, date], int] = field(default_factory=dict)
    reports: dict[tuple[str, date], dict[str, Any]] = field(default_factory=dict)
    errors: dict[tuple[str, date], list[str]] = field(default_factory=dict)


def shard_locks(layout: HomeLayout) -> Callable[[str], AbstractContextManager[None]]:
    """shard -> this host's lock on the read-replace-write of its shard-day objects
    (``HOME/.state/locks/lake-<shard>.lock``); the telemetry stage and migrate-lake hold it."""

    def lock(shard: str) -> AbstractContextManager[None]:
        where = f"shard {shard} of {layout.lake.root}"
        return file_lock(layout.lock(f"lake-{shard}"), LAKE_LOCK_TIMEOUT_S, where)

    return lock


def ingest_vehicle_days(
    landing_dir: Path,
    home: Path,
    days_by_vehicle: dict[str, list[date]],
    run_id: str | None,
    log: logging.Logger | Any,
    batch_days: int = BATCH_DAYS,
    workers: int | None = None,
) -> TelemetryStageResult:
    """Build every vehicle-day, validate each batch in one GX pass, write it, update the quarantine.

    ``landing_dir``: the landing zone (read-only); ``home``: the pipeline's HOME (lake and file index
    under it, see ``pipelines.layout``); ``workers``: processes that build days (default
    ``settings.ingest_workers()``; 1 builds them in this process).
    """
    workers = settings.ingest_workers() if workers is None else workers
    layout = HomeLayout(home)
    lake_root = layout.lake.root
    # A run killed mid-write (SIGKILL, OOM, power) leaves its temporary files; the first stage of
    # every run, from the CLI or the sensor, sweeps them (the targets kept their previous version).
    for path in clean_temporaries(layout.written_trees, folders=[layout.local_root]):
        log.info(f"removed {path}, a temporary file a killed run left")
    for path in clean_staging(layout.lake_staging):
        log.info(f"removed {path}, the staging folder of a killed run")
    layout.lake.refuse_legacy()
    result = TelemetryStageResult()
    staging = staging_dir(layout.lake_staging)
    locks = shard_locks(layout)
    writer = ShardDayWriter(lake_root, staging, lock=locks)
    try:
        batches, pooled = _build_all(
            landing_dir, layout, days_by_vehicle, staging, writer, result, log, workers, batch_days
        )
        # Judged once the workers are gone, in a process of their own when there were workers: GX
        # imported here would stay through the trips step's workers, the run's memory peak.
        validated: list[tuple[str, date]] = []
        quarantined: list[quarantine.QuarantineEntry] = []
        # The objects are written while the suite judges the same staged days: the writes wait on the
        # disk, the judging on GX (the two-year default: 9.7 s of writes beside 13.6 s of judging,
        # one after the other before). Both read the staging folder, which the writer leaves in place.
        with (
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="lake-writer") as io,
            own_validation_process() if pooled and batches else nullcontext(),
        ):
            written = io.submit(writer.flush)
            verdicts = [_judge(pooled, staging, list(b.rows), b.reports, run_id) for b in batches]
            for batch, pending in zip(batches, verdicts, strict=True):
                verdict = pending()
                # An ingest error quarantines a day only when it left the day without data: an unreadable
                # file beside good ones is named in the log, but must not hold back what the good files make.
                entries_q = verdict.quarantined + [
                    quarantine.QuarantineEntry(v, d, "ingest error", "\n".join(msgs), run_id)
                    for (v, d), msgs in batch.errors.items()
                    if msgs and batch.rows[(v, d)] == 0
                ]
                validated += batch.rows.keys()
                quarantined += entries_q
                result.add_batch(batch.rows, batch.reports, verdict, entries_q)
            # The objects first, then the verdicts: a crash between them leaves the old verdicts over
            # new data, which the rerun corrects, never a day let through on data it was not judged on.
            written.result()
        if validated or quarantined:
            quarantine.update(lake_root, validated=validated, entries=quarantined, lock=locks)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    # What the writes freed (pyarrow's pool, glibc's heap) would stay in this process through the
    # trips step's workers: given back now.
    release_memory()
    return result


def _build_all(
    landing_dir: Path,
    layout: HomeLayout,
    days_by_vehicle: dict[str, list[date]],
    staging: Path,
    writer: ShardDayWriter,
    result: TelemetryStageResult,
    log: logging.Logger | Any,
    workers: int,
    batch_days: int,
) -> tuple[list[_Batch], bool]:
    """Build and stage every vehicle-day (in the worker pool when there are enough of them), logging
    their issues; returns the batches to judge and whether the pool built them. A vehicle whose folder
    cannot be read is refused (in ``result``) and never stops the others."""
    batches: list[_Batch] = []
    logged: set[str] = set()
    with worker_pool(workers, sum(len(d) for d in days_by_vehicle.values()), POOL_MIN_DAYS) as pool:
        for vehicle_id, days in days_by_vehicle.items():
            vehicle_dir = landing_dir / vehicle_id
            try:
                config = read_vehicle_config(vehicle_dir)
                entries = build_index(vehicle_dir, config, layout.file_index(vehicle_id))
            except (IngestError, OSError) as exc:
                reason = (
                    str(exc.issue()) if isinstance(exc, IngestError) else f"cannot index the folder ({exc})"
                )
                result.refused[vehicle_id] = reason
                log.error(f"{vehicle_id}: refused: {reason}")
                continue
            builds = _built_days(pool, workers, vehicle_id, vehicle_dir, config, days, entries, staging)
            for days_of_batch in _batches(days, batch_days):
                batch = _Batch()
                for day, built in zip(days_of_batch, builds, strict=False):
                    key = (vehicle_id, day)
                    writer.staged(vehicle_id, day)
                    batch.rows[key], batch.reports[key] = built.rows, built.report
                    batch.errors[key] = _day_errors(built, day)
                    result.warnings += _log_issues(built, vehicle_id, day, logged, log)
                batches.append(batch)
        return batches, pool is not None
