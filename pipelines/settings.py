"""Where things live and how the pipeline behaves, from environment variables with sane defaults.

Every path and knob the code needs comes from here, so one code base runs on a laptop, a server or
a container without edits. Defaults put everything under the working directory's ``data/``.

| variable | default | meaning |
|---|---|---|
| ``EV_ENERGY_LANDING`` | ``./data/landing`` | raw uploads, ``<landing>/<vehicle_id>/`` (read-only to us) |
| ``EV_ENERGY_HOME`` | ``./data/home`` | outputs: ``lake/``, ``warehouse.duckdb``, ``published/`` |
| ``EV_ENERGY_TIMEZONE`` | ``Europe/Brussels`` | default local time zone of vehicles and schedules |
| ``EV_ENERGY_START_DATE`` | first day in the data | first day of the daily partitions |
| ``EV_ENERGY_EXPECTATIONS`` | ``<repo>/expectations`` | the GX suites and analyst decisions |
| ``EV_ENERGY_SHARED`` | ``<repo>/../shared`` | the team's shared reference data (tests only) |
"""

from __future__ import annotations

import json
import os
import re
from datetime import UTC, date, datetime, timedelta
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


FALLBACK_START = date(2013, 1, 1)
_DATE_IN_NAME = re.compile(r"(\d{4})-(\d{2})-(\d{2})")


def partitions_start_date() -> date:
    """``EV_ENERGY_START_DATE``, else the first day in the data, else 2013-01-01 (the paper's start).

    "The first day in the data" comes from the ingest file index when one exists, else from dates in
    the landing zone's file names; reading raw files at definition load would be too slow.
    """
    raw = os.environ.get("EV_ENERGY_START_DATE")
    if raw:
        try:
            return date.fromisoformat(raw)
        except ValueError:
            raise ValueError(f"EV_ENERGY_START_DATE must be YYYY-MM-DD, got {raw!r}") from None
    return first_day_in_data(landing_dir(), home_dir() / ".state" / "file_index") or FALLBACK_START


def first_day_in_data(landing: Path, index_dir: Path) -> date | None:
    starts = []
    for index in sorted(index_dir.glob("*.json")) if index_dir.is_dir() else []:
        try:
            files = json.loads(index.read_text()).get("files", {})
        except (OSError, ValueError):
            continue
        starts += [f["start_us"] for f in files.values() if isinstance(f, dict) and f.get("start_us")]
    if starts:
        # A day earlier than the first UTC timestamp covers every time zone's local day.
        return datetime.fromtimestamp(min(starts) / 1e6, UTC).date() - timedelta(days=1)
    days = []
    for path in landing.glob("*/*") if landing.is_dir() else []:
        match = _DATE_IN_NAME.search(path.name)
        if match:
            try:
                days.append(date(*map(int, match.groups())))
            except ValueError:
                continue
    return min(days) if days else None
