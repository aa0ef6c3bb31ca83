"""Where things live and how the pipeline behaves, from environment variables with sane defaults.

Every path and knob the code needs comes from here, so one code base runs on a laptop, a server or
a container without edits. Defaults put everything under the working directory's ``data/``.

| variable | default | meaning |
|---|---|---|
| ``EV_ENERGY_LANDING`` | ``./data/landing`` | raw uploads, ``<landing>/<vehicle_id>/`` (read-only to us) |
| ``EV_ENERGY_HOME`` | ``./data/home`` | outputs: ``lake/``, ``warehouse.duckdb``, ``published/`` |
| ``EV_ENERGY_TIMEZONE`` | ``Europe/Brussels`` | default local time zone of vehicles and schedules |
| ``EV_ENERGY_START_DATE`` | ``2013-01-01`` | first day of the daily partitions |
| ``EV_ENERGY_EXPECTATIONS`` | ``<repo>/expectations`` | the GX suites and analyst decisions |
| ``EV_ENERGY_SHARED`` | ``<repo>/../shared`` | the team's shared reference data (tests only) |
"""

from __future__ import annotations

import os
from datetime import date
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]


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


def partitions_start_date() -> date:
    raw = os.environ.get("EV_ENERGY_START_DATE", "2013-01-01")
    try:
        return date.fromisoformat(raw)
    except ValueError:
        raise ValueError(f"EV_ENERGY_START_DATE must be YYYY-MM-DD, got {raw!r}") from None
