"""A one-machine cluster for the tests and bench/cluster_vs_local.py: a Postgres Dagster instance, the
daemon with the QueuedRunCoordinator, Celery workers (Redis broker), the lake on an S3 endpoint.

Everything is configured the way a deployment is, through environment variables and
``deploy/dagster-postgres.yaml`` (docs/deploy.md); nothing here sets a path or URL in code that a
deployment would not set in its environment.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import dagster as dg
from services import S3, VENV_BIN, Postgres

from assets.jobs import MODELS_JOB, VEHICLE_DAYS_JOB
from assets.partitions import VEHICLE, shard_backfill
from assets.trips import WAREHOUSE_POOL
from pipelines import settings
from pipelines.fleet import shard_runs

REPO = Path(__file__).resolve().parents[1]
WORKSPACE = REPO / "workspace.yaml"
# The sensors would request runs of their own for the landing zone; the tests and the bench launch
# exactly the runs `ev-energy run` makes, to compare like with like.
SENSORS = ("landing_files", "models_after_vehicle_days")
BATCH_TAG = "ev_energy/batch"
CELERY_TASK_TAG = "dagster-celery/task_id"


@dataclass
class Cluster:
    env: dict[str, str]
    dagster_home: Path
    logs: Path
    procs: list[subprocess.Popen] = field(default_factory=list)

    def instance(self) -> dg.DagsterInstance:
        """The Postgres instance (the ``DAGSTER_PG_*`` variables must be in this process's environment)."""
        return dg.DagsterInstance.from_config(str(self.dagster_home))

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "w")  # noqa: SIM115 (kept open for the process)
        proc = subprocess.Popen(
            args, cwd=REPO, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        self.procs.append(proc)
        return proc

    def launch(self, job: str, tags: dict[str, str], config: dict | None = None) -> subprocess.Popen:
        """Queue one run of ``job`` (``dagster job launch``: the daemon dequeues it, Celery runs it)."""
        args = [str(VENV_BIN / "dagster"), "job", "launch", "-w", str(WORKSPACE), "-j", job]
        args += ["--tags", json.dumps(tags)] + (["--config-json", json.dumps(config)] if config else [])
        return subprocess.Popen(
            args,
            cwd=REPO,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def wait(self, batch: str, count: int, timeout: float = 900) -> list[dg.DagsterRun]:
        """The ``count`` runs tagged ``batch``, once all have finished (TimeoutError otherwise)."""
        instance = self.instance()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            runs = instance.get_runs(dg.RunsFilter(tags={BATCH_TAG: batch}))
            if len(runs) >= count and all(r.is_finished for r in runs):
                return runs
            for proc in self.procs:
                if proc.poll() is not None:
                    raise RuntimeError(f"{proc.args[:3]} exited with {proc.returncode}: see {self.logs}")
            time.sleep(1.0)
        raise TimeoutError(f"runs of batch {batch} not finished after {timeout:.0f} s (logs: {self.logs})")

    def stop(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)  # the worker's and daemon's own children too
        for proc in self.procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)


def cluster_env(
    root: Path, landing: Path, broker: str, postgres: Postgres, s3: S3, bucket: str
) -> dict[str, str]:
    """The environment every process of the cluster shares (as every host of a deployment would)."""
    env = {**settings.DAGSTER_DEFAULTS, **os.environ}
    env.update(postgres.env())
    env.update(s3.env())
    env.update(
        {
            "DAGSTER_HOME": str(root / "dagster"),
            "EV_ENERGY_INSTANCE": "postgres",
            "EV_ENERGY_HOME": f"s3://{bucket}/home",
            "EV_ENERGY_WAREHOUSE": str(root / "warehouse"),
            "EV_ENERGY_LANDING": str(landing),
            "EV_ENERGY_CELERY_BROKER": f"{broker}/0",
            "EV_ENERGY_CELERY_BACKEND": f"{broker}/1",
            # Inside a run on a worker: its steps in the worker's process (the run is the unit spread).
            "EV_ENERGY_EXECUTOR": "in_process",
            "EV_ENERGY_INGEST_WORKERS": "1",
            # The worker and the daemon shell out to `celery` and `dagster` by name.
            "PATH": f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}",
        }
    )
    return env


@contextlib.contextmanager
def running_cluster(env: dict[str, str], root: Path, workers: int = 2) -> Iterator[Cluster]:
    """The daemon and ``workers`` Celery worker processes on a fresh Postgres instance."""
    home = Path(env["DAGSTER_HOME"])
    home.mkdir(parents=True)
    shutil.copy(settings.DAGSTER_POSTGRES_YAML, home / "dagster.yaml")
    logs = root / "logs"
    logs.mkdir()
    cluster = Cluster(env, home, logs)
    try:
        cluster.start(
            "worker",
            [
                str(VENV_BIN / "celery"),
                "-A",
                "assets.worker",
                "worker",
                "-Q",
                "dagster",
                "--loglevel",
                "INFO",
                "--concurrency",
                str(workers),
                "--prefetch-multiplier=1",
                "-n",
                f"ev-energy-{uuid.uuid4().hex[:6]}@%h",
            ],
        )
        # The daemon must not see the sensors running; the worker boots meanwhile. The schema is made
        # first, here, so the two commands below do not both create the same tables.
        instance = cluster.instance()
        # The warehouse pool's slot is made before any run, as docs/deploy.md's set-up does: made
        # lazily (default_limit) by two runs' first steps at once, it once left a step pending beside
        # the free slot until the test timed out.
        instance.event_log_storage.set_concurrency_slots(WAREHOUSE_POOL, 1)
        instance.dispose()
        # Side by side: each command loads the code location (tens of seconds on a loaded machine).
        stops = [
            subprocess.Popen(
                [str(VENV_BIN / "dagster"), "sensor", "stop", "-w", str(WORKSPACE), sensor],
                cwd=REPO,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for sensor in SENSORS
        ]
        for stop in stops:
            _, err = stop.communicate(timeout=300)
            if stop.returncode != 0:
                raise RuntimeError(f"{' '.join(stop.args[1:4])} failed: {err[-2000:]}")
        cluster.start("daemon", [str(VENV_BIN / "dagster-daemon"), "run", "-w", str(WORKSPACE)])
        yield cluster
    finally:
        cluster.stop()


def run_fleet(cluster: Cluster, spans: dict[str, tuple[date, date]]) -> tuple[list[dg.DagsterRun], float]:
    """`ev-energy run` on the cluster: its runs (``pipelines.fleet.shard_runs``: one per shard over its
    vehicles' spans, filtered to them), then the models run once they all finished. Returns every run
    and the seconds from the first launch to the last end."""
    cluster.instance().add_dynamic_partitions(VEHICLE, sorted(spans))
    plan = shard_runs(spans)
    batch = uuid.uuid4().hex[:12]
    started = time.perf_counter()
    launches = []
    for run in plan:
        tags, config = shard_backfill(run.shard, run.first, run.last, run.vehicles)
        launches.append(cluster.launch(VEHICLE_DAYS_JOB, {**tags, BATCH_TAG: batch}, config))
    for proc in launches:
        _, err = proc.communicate(timeout=300)
        if proc.returncode != 0:
            raise RuntimeError(f"dagster job launch failed: {err[-2000:]}")
    runs = cluster.wait(batch, len(plan))
    if any(r.status != dg.DagsterRunStatus.SUCCESS for r in runs):
        return runs, time.perf_counter() - started  # no models over a failed ingest
    models_batch = f"{batch}-models"
    models = cluster.launch(MODELS_JOB, {BATCH_TAG: models_batch})
    _, err = models.communicate(timeout=300)
    if models.returncode != 0:
        raise RuntimeError(f"dagster job launch failed: {err[-2000:]}")
    runs += cluster.wait(models_batch, 1)
    return runs, time.perf_counter() - started
