"""Where things live and how the pipeline behaves, from environment variables with sane defaults.

Every path and knob the code needs comes from here, so one code base runs on a laptop, a server or
a container without edits. Defaults put everything under the working directory's ``data/``.

| variable | default | meaning |
|---|---|---|
| ``EV_ENERGY_LANDING`` | ``./data/landing`` | raw uploads, ``<landing>/<vehicle_id>/`` (read-only to us) |
| ``EV_ENERGY_HOME`` | ``./data/home`` | outputs: ``lake/``, ``warehouse.duckdb``, ``published/``; or ``s3://bucket/prefix`` for the lake and ``published/`` |
| ``EV_ENERGY_WAREHOUSE`` | ``./data/warehouse`` | with an ``s3://`` HOME: the local folder of ``warehouse.duckdb``, its build copy, the file index, logs |
| ``EV_ENERGY_S3_ENDPOINT`` | ``AWS_ENDPOINT_URL``, else AWS | the S3 endpoint URL of an ``s3://`` HOME (credentials: ``AWS_ACCESS_KEY_ID``, ``AWS_SECRET_ACCESS_KEY``) |
| ``EV_ENERGY_TIMEZONE`` | ``Europe/Brussels`` | default local time zone of vehicles and schedules |
| ``EV_ENERGY_START_DATE`` | ``2010-12-01`` | first day of the daily partitions (a literal, not read from data) |
| ``EV_ENERGY_EXPECTATIONS`` | ``<repo>/expectations`` | the GX suites and analyst decisions |
| ``EV_ENERGY_SHARED`` | ``<repo>/../shared`` | the team's shared reference data (tests only) |
| ``EV_ENERGY_STALE_AFTER_HOURS`` | ``72`` | a vehicle silent this long fails the freshness check |
| ``EV_ENERGY_EXECUTOR`` | ``multiprocess`` | the UI's executor: multiprocess, in_process, k8s, celery |
| ``EV_ENERGY_STEP_START`` | ``forkserver`` | how the multiprocess executor starts a step: ``forkserver`` (forked from one server per run that imported the code and the steps' libraries once; about 150 MiB more at the run's peak) or ``spawn`` (a fresh interpreter per step, Dagster's default; the only one where there is no forkserver) |
| ``EV_ENERGY_INSTANCE`` | ``sqlite`` | the Dagster instance a new ``DAGSTER_HOME`` is seeded with: ``sqlite`` (one machine) or ``postgres`` (``deploy/dagster-postgres.yaml``: Postgres, queued runs launched on Celery workers) |
| ``EV_ENERGY_CELERY_BROKER`` | ``redis://127.0.0.1:6379/0`` | the Celery broker of the run launcher, the workers and ``EV_ENERGY_EXECUTOR=celery`` |
| ``EV_ENERGY_CELERY_BACKEND`` | a Redis broker's database 1, else ``rpc://`` | the Celery result backend (run monitoring reads task states there) |
| ``EV_ENERGY_LOG_LEVEL`` | ``WARNING`` | Dagster's console log level for ``ev-energy run --verbose`` |
| ``EV_ENERGY_INGEST_WORKERS`` | the cores | processes that build vehicle-days in parallel in the telemetry stage (1: in-process; always 1 in a daemonic process) |
| ``EV_ENERGY_MODEL_WORKERS`` | the cores | processes that run the model stage's independent fits (1: in-process, as below ``models.stage.POOL_MIN_TRIPS`` trips; always 1 in a daemonic process, e.g. a Celery prefork worker) |
| ``EV_ENERGY_GX_PROCESS_DAYS`` | ``7`` | an ``ev-energy run --start A --end B`` over at most this many days runs its GX validations in one separate process, which imports GX while the run starts (``pipelines.quality.gx.validation_process``; about 300 MiB); 0: none (a telemetry step whose days workers built judges them in a process of its own either way) |
| ``EV_ENERGY_WAREHOUSE_WORKERS`` | the cores | processes that compute the trips and segments passes in parallel (1: in-process; always 1 in a daemonic process); the build database keeps one writer |
| ``EV_ENERGY_DEM`` | none | a GeoTIFF of terrain heights (m, any CRS) sampled at trip ends for the net elevation (``pipelines/dem.py``) |
| ``EV_ENERGY_SHARDS`` | ``4`` | vehicle shards of a fleet (`pipelines.shards`), fixed at deploy; a shard-day is one lake object and one partition (docs/deploy.md: 16 for 10 000 cars) |
| ``EV_ENERGY_DUCKDB_MEMORY`` | ``512MB`` | memory limit of every read-write DuckDB connection of the pipeline and of each warehouse worker's in-memory one (beyond it DuckDB spills to ``HOME/.build/duckdb_tmp``) |
| ``DAGSTER_HOME`` | ``<home>/.dagster`` | the Dagster instance ``ev-energy run`` and ``scripts/ui.sh`` share |
| ``DAGSTER_EMIT_PARTITION_SUBSET_IN_PLANNED_EVENTS`` | ``true`` | Dagster's own switch: one "materialization planned" event per asset for a run over a partition range, not one per partition (:data:`DAGSTER_DEFAULTS`) |
| ``DAGSTER_EVENT_BATCH_SIZE`` | ``1000`` | Dagster's own switch: a step's materializations of many partitions reach the event storage in batches of this many, each written at once (:data:`DAGSTER_DEFAULTS`); ``0``: one by one |
"""

from __future__ import annotations

import multiprocessing
import os
import re
import shutil
from datetime import date, timedelta
from pathlib import Path

from pipelines.layout import HomeLayout
from pipelines.objectstore import ObjectPath, is_uri

REPO_ROOT = Path(__file__).resolve().parents[1]
# The instance configuration a new DAGSTER_HOME starts from (SQLite, pools, no first-visit dialog).
DAGSTER_YAML = REPO_ROOT / "deploy" / "dagster.yaml"
# The same for a cluster: runs, events and pools in PostgreSQL, runs queued and launched on Celery.
DAGSTER_POSTGRES_YAML = REPO_ROOT / "deploy" / "dagster-postgres.yaml"
INSTANCES = {"sqlite": DAGSTER_YAML, "postgres": DAGSTER_POSTGRES_YAML}
DEFAULT_BROKER = "redis://127.0.0.1:6379/0"
# Dagster settings that only its environment sets, defaulted for every process that creates runs (the
# command line here; the UI and daemon through scripts/ui.sh and docs/deploy.md). A run over a range of
# partitions otherwise writes one planned event per asset and partition before its first step: 2 184
# events and 96 s of a 10-minute two-year run. The price: a failed run's partitions show as missing,
# not failed, in the UI; nothing here reads that status (the run's outcome is in ``vehicle_days``).
# A step's materializations of many partitions are also handed to the event storage as batches of up
# to DAGSTER_EVENT_BATCH_SIZE, written at once (PostgreSQL's storage; for SQLite, assets/event_log.py):
# 727 events a step in the two-year run, otherwise two transactions each.
DAGSTER_DEFAULTS = {
    "DAGSTER_EMIT_PARTITION_SUBSET_IN_PLANNED_EVENTS": "true",
    "DAGSTER_EVENT_BATCH_SIZE": "1000",
}


def _path(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default.resolve()


def landing_dir() -> Path:
    return _path("EV_ENERGY_LANDING", Path.cwd() / "data" / "landing")


def home_dir() -> Path | ObjectPath:
    """``EV_ENERGY_HOME``: a local folder (default ``./data/home``) or an ``s3://bucket/prefix``."""
    raw = os.environ.get("EV_ENERGY_HOME")
    return home_location(raw) if raw else (Path.cwd() / "data" / "home").resolve()


def home_location(value: str | os.PathLike[str] | ObjectPath) -> Path | ObjectPath:
    """A HOME from its spelling: an ``s3://`` URI becomes an object-store location with the endpoint
    (``EV_ENERGY_S3_ENDPOINT``) and local folder (``EV_ENERGY_WAREHOUSE``) of this environment; anything
    else is a local path."""
    if isinstance(value, ObjectPath):
        return value
    if is_uri(value):
        return ObjectPath(value, local=warehouse_dir(), endpoint=s3_endpoint())
    return Path(value).expanduser().resolve()


def warehouse_dir() -> Path:
    """``EV_ENERGY_WAREHOUSE`` (default ``./data/warehouse``): the local side of an object-store HOME."""
    return _path("EV_ENERGY_WAREHOUSE", Path.cwd() / "data" / "warehouse")


def s3_endpoint() -> str | None:
    """``EV_ENERGY_S3_ENDPOINT``, else the standard ``AWS_ENDPOINT_URL``, else None (AWS itself)."""
    return os.environ.get("EV_ENERGY_S3_ENDPOINT") or os.environ.get("AWS_ENDPOINT_URL") or None


def expectations_dir() -> Path:
    return _path("EV_ENERGY_EXPECTATIONS", REPO_ROOT / "expectations")


def shared_dir() -> Path:
    return _path("EV_ENERGY_SHARED", REPO_ROOT.parent / "shared")


def real_data(name: str) -> Path:
    """``<shared>/data/<name>`` (:func:`shared_dir`) when present, else the subset of it vendored in
    ``tests/data`` (``tests/data/SOURCE.md``): a clean clone without the shared folder still has it."""
    shared = shared_dir() / "data" / name
    return shared if shared.is_dir() else REPO_ROOT / "tests" / "data" / name


def dem_path() -> Path | None:
    """``EV_ENERGY_DEM``: a DEM GeoTIFF for the trips' net elevation (``pipelines/dem.py``); unset: none."""
    raw = os.environ.get("EV_ENERGY_DEM")
    return Path(raw).expanduser() if raw else None


def default_timezone() -> str:
    return os.environ.get("EV_ENERGY_TIMEZONE", "Europe/Brussels")


# The first production Nissan Leafs were delivered in December 2010: no log this pipeline reads is older.
# A literal, so the definitions never depend on what lies in the landing zone when they load.
DEFAULT_START_DATE = date(2010, 12, 1)


def partitions_start_date() -> date:
    """The first day of the daily partitions: ``EV_ENERGY_START_DATE`` (YYYY-MM-DD), else 2010-12-01."""
    raw = os.environ.get("EV_ENERGY_START_DATE")
    if not raw:
        return DEFAULT_START_DATE
    try:
        return date.fromisoformat(raw)
    except ValueError:
        raise ValueError(f"EV_ENERGY_START_DATE must be YYYY-MM-DD, got {raw!r}") from None


def stale_after() -> timedelta:
    """``EV_ENERGY_STALE_AFTER_HOURS`` (default 72): a vehicle silent this long is flagged."""
    raw = os.environ.get("EV_ENERGY_STALE_AFTER_HOURS", "72")
    try:
        return timedelta(hours=float(raw))
    except ValueError:
        raise ValueError(f"EV_ENERGY_STALE_AFTER_HOURS must be a number of hours, got {raw!r}") from None


def executor_name() -> str:
    """``EV_ENERGY_EXECUTOR`` (default ``multiprocess``): where the UI's and daemon's steps run."""
    return os.environ.get("EV_ENERGY_EXECUTOR", "multiprocess")


STEP_STARTS = ("forkserver", "spawn")


def step_start_method() -> str:
    """``EV_ENERGY_STEP_START`` (default ``forkserver``): how the multiprocess executor starts a step."""
    method = os.environ.get("EV_ENERGY_STEP_START", "forkserver")
    if method not in STEP_STARTS:
        raise ValueError(f"EV_ENERGY_STEP_START must be one of {', '.join(STEP_STARTS)}; got {method!r}")
    return method


def instance_kind() -> str:
    """``EV_ENERGY_INSTANCE`` (default ``sqlite``): which ``deploy/`` yaml seeds a new ``DAGSTER_HOME``."""
    kind = os.environ.get("EV_ENERGY_INSTANCE", "sqlite")
    if kind not in INSTANCES:
        raise ValueError(f"EV_ENERGY_INSTANCE must be one of {', '.join(INSTANCES)}; got {kind!r}")
    return kind


def celery_broker() -> str:
    """``EV_ENERGY_CELERY_BROKER`` (default ``redis://127.0.0.1:6379/0``): never Celery's own default,
    RabbitMQ on localhost, which nothing here runs."""
    return os.environ.get("EV_ENERGY_CELERY_BROKER") or DEFAULT_BROKER


def celery_backend() -> str:
    """``EV_ENERGY_CELERY_BACKEND``, else database 1 of a Redis broker (else ``rpc://``, Celery's
    result channel over an AMQP broker)."""
    raw = os.environ.get("EV_ENERGY_CELERY_BACKEND")
    if raw:
        return raw
    broker = celery_broker()
    if broker.startswith(("redis://", "rediss://")):
        base, _, db = broker.rpartition("/")
        return f"{base}/1" if db.isdigit() and "//" in base else f"{broker.rstrip('/')}/1"
    return "rpc://"


def log_level() -> str:
    """``EV_ENERGY_LOG_LEVEL`` (default WARNING): Dagster's console log level for ``ev-energy run --verbose``."""
    return os.environ.get("EV_ENERGY_LOG_LEVEL", "WARNING").upper()


def ingest_workers() -> int:
    """``EV_ENERGY_INGEST_WORKERS`` (default: the cores this process may run on): vehicle-day builders."""
    return _workers("EV_ENERGY_INGEST_WORKERS")


def model_workers() -> int:
    """``EV_ENERGY_MODEL_WORKERS`` (default: the cores this process may run on): the model fits' processes."""
    return _workers("EV_ENERGY_MODEL_WORKERS")


def warehouse_workers() -> int:
    """``EV_ENERGY_WAREHOUSE_WORKERS`` (default: the cores this process may run on): the processes that
    compute the trips and segments passes (``pipelines.warehouse.parts``)."""
    return _workers("EV_ENERGY_WAREHOUSE_WORKERS")


def gx_process_days() -> int:
    """``EV_ENERGY_GX_PROCESS_DAYS`` (default 7): the longest ``ev-energy run`` range, in days, that
    validates in a separate process (``pipelines.quality.gx.validation_process``); 0: none does (a
    telemetry step whose days workers built judges them in a process of its own either way)."""
    return _whole_number("EV_ENERGY_GX_PROCESS_DAYS", os.environ.get("EV_ENERGY_GX_PROCESS_DAYS", "7"), 0)


def _whole_number(variable: str, raw: str, minimum: int) -> int:
    """``raw``, the value of ``variable``, as a whole number of at least ``minimum``."""
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"{variable} must be a whole number, got {raw!r}") from None
    if value < minimum:
        raise ValueError(f"{variable} must be at least {minimum}, got {value}")
    return value


def _workers(variable: str) -> int:
    raw = os.environ.get(variable)
    if not raw:
        workers = max(
            1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        )
    else:
        workers = _whole_number(variable, raw, 1)
    # A daemonic process may not start children ("daemonic processes are not allowed to have
    # children"): a run executed inside a Celery prefork worker is one, so it works in-process there.
    return 1 if multiprocessing.current_process().daemon else workers


_MEMORY = re.compile(r"\d+(\.\d+)?\s*(B|KB|MB|GB|TB|KIB|MIB|GIB|TIB)", re.IGNORECASE)


def duckdb_memory() -> str:
    """``EV_ENERGY_DUCKDB_MEMORY`` (default ``512MB``): DuckDB's ``memory_limit`` for the build database.

    DuckDB's own default is 80 % of the machine's RAM, which it takes before it spills; the pipeline
    shares the machine with its workers and the UI, so it asks for a bounded share (issue 16).
    """
    raw = os.environ.get("EV_ENERGY_DUCKDB_MEMORY", "512MB").strip()
    if not _MEMORY.fullmatch(raw):
        raise ValueError(f"EV_ENERGY_DUCKDB_MEMORY must be a size such as 512MB or 2GiB, got {raw!r}")
    return raw


def dagster_home(home: Path | ObjectPath | None = None) -> Path:
    """``DAGSTER_HOME`` if set, else ``<home>/.dagster`` (``home``: else ``EV_ENERGY_HOME``).

    One default for ``ev-energy run`` and ``scripts/ui.sh``, so the UI shows what the command line did.
    """
    return _path("DAGSTER_HOME", HomeLayout(home_location(home) if home else home_dir()).dagster_home)


def apply_dagster_defaults() -> None:
    """Set each of :data:`DAGSTER_DEFAULTS` in this process's environment unless already set."""
    for name, value in DAGSTER_DEFAULTS.items():
        os.environ.setdefault(name, value)


def prepare_dagster_home(home: Path | ObjectPath | None = None) -> Path:
    """The instance folder of :func:`dagster_home`, created and seeded with the ``deploy/`` yaml of
    ``EV_ENERGY_INSTANCE`` (``dagster.yaml``, or ``dagster-postgres.yaml`` for a cluster); applies
    :func:`apply_dagster_defaults` to this process, which is about to open it."""
    apply_dagster_defaults()
    path = dagster_home(home)
    path.mkdir(parents=True, exist_ok=True)
    if not (path / "dagster.yaml").exists():
        shutil.copy(INSTANCES[instance_kind()], path / "dagster.yaml")
    return path
