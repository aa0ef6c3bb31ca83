"""Where things live and how the pipeline behaves, from environment variables with sane defaults.

Every path and knob the code needs comes from here, so one code base runs on a laptop, a server or
a container without edits. Defaults put everything under the working directory's ``data/``.

| variable | default | meaning |
|---|---|---|
| ``EV_ENERGY_LANDING`` | ``./data/landing`` | raw uploads, ``<landing>/<vehicle_id>/`` (read-only to us) |
| ``EV_ENERGY_HOME`` | ``./data/home`` | outputs: ``lake/``, ``warehouse.duckdb``, ``published/`` |
| ``EV_ENERGY_TIMEZONE`` | ``Europe/Brussels`` | default local time zone of vehicles and schedules |
| ``EV_ENERGY_START_DATE`` | ``2010-12-01`` | first day of the daily partitions (a literal, not read from data) |
| ``EV_ENERGY_EXPECTATIONS`` | ``<repo>/expectations`` | the GX suites and analyst decisions |
| ``EV_ENERGY_SHARED`` | ``<repo>/../shared`` | the team's shared reference data (tests only) |
| ``EV_ENERGY_STALE_AFTER_HOURS`` | ``72`` | a vehicle silent this long fails the freshness check |
| ``EV_ENERGY_EXECUTOR`` | ``multiprocess`` | the UI's executor: multiprocess, in_process, k8s, celery |
| ``EV_ENERGY_LOG_LEVEL`` | ``WARNING`` | Dagster's console log level for ``ev-energy run --verbose`` |
| ``EV_ENERGY_INGEST_WORKERS`` | the cores | processes that build vehicle-days in parallel in the telemetry stage (1: in-process) |
| ``EV_ENERGY_SHARDS`` | ``16`` | vehicle shards of a fleet (`pipelines.shards`), fixed at deploy |
| ``DAGSTER_HOME`` | ``<home>/.dagster`` | the Dagster instance ``ev-energy run`` and ``scripts/ui.sh`` share |
"""

from __future__ import annotations

import os
import shutil
from datetime import date, timedelta
from pathlib import Path

from pipelines.layout import HomeLayout

REPO_ROOT = Path(__file__).resolve().parents[1]
# The instance configuration a new DAGSTER_HOME starts from (SQLite, pools, no first-visit dialog).
DAGSTER_YAML = REPO_ROOT / "deploy" / "dagster.yaml"


def _path(name: str, default: Path) -> Path:
    value = os.environ.get(name)
    return Path(value).expanduser().resolve() if value else default.resolve()


def landing_dir() -> Path:
    return _path("EV_ENERGY_LANDING", Path.cwd() / "data" / "landing")


def home_dir() -> Path:
    return _path("EV_ENERGY_HOME", Path.cwd() / "data" / "home")


def expectations_dir() -> Path:
    return _path("EV_ENERGY_EXPECTATIONS", REPO_ROOT / "expectations")


def shared_dir() -> Path:
    return _path("EV_ENERGY_SHARED", REPO_ROOT.parent / "shared")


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


def log_level() -> str:
    """``EV_ENERGY_LOG_LEVEL`` (default WARNING): Dagster's console log level for ``ev-energy run --verbose``."""
    return os.environ.get("EV_ENERGY_LOG_LEVEL", "WARNING").upper()


def ingest_workers() -> int:
    """``EV_ENERGY_INGEST_WORKERS`` (default: the cores this process may run on): vehicle-day builders."""
    raw = os.environ.get("EV_ENERGY_INGEST_WORKERS")
    if not raw:
        return max(
            1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        )
    try:
        workers = int(raw)
    except ValueError:
        raise ValueError(f"EV_ENERGY_INGEST_WORKERS must be a whole number, got {raw!r}") from None
    if workers < 1:
        raise ValueError(f"EV_ENERGY_INGEST_WORKERS must be at least 1, got {workers}")
    return workers


def dagster_home(home: Path | None = None) -> Path:
    """``DAGSTER_HOME`` if set, else ``<home>/.dagster`` (``home``: else ``EV_ENERGY_HOME``).

    One default for ``ev-energy run`` and ``scripts/ui.sh``, so the UI shows what the command line did.
    """
    return _path("DAGSTER_HOME", HomeLayout(Path(home) if home else home_dir()).dagster_home)


def prepare_dagster_home(home: Path | None = None) -> Path:
    """The instance folder of :func:`dagster_home`, created and seeded with ``deploy/dagster.yaml``."""
    path = dagster_home(home)
    path.mkdir(parents=True, exist_ok=True)
    if not (path / "dagster.yaml").exists():
        shutil.copy(DAGSTER_YAML, path / "dagster.yaml")
    return path
