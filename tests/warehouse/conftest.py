"""Fixtures: a lake holding the synthetic scenario, and a Warehouse over a temporary HOME."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipelines.ingest.stage import ingest_vehicle_days
from pipelines.landing import days_with_data
from pipelines.warehouse import Warehouse

from .scenario import Scenario


@pytest.fixture(scope="session")
def scenario() -> Scenario:
    return Scenario()


@pytest.fixture
def home(tmp_path: Path, scenario: Scenario) -> Path:
    scenario.write(tmp_path / "lake")
    return tmp_path


@pytest.fixture
def lake(home: Path) -> Path:
    return home / "lake"


@pytest.fixture
def wh(home: Path) -> Warehouse:
    return Warehouse(home)


class Quiet:
    """A log that drops every message (the simulated faults are reported; not these tests' subject)."""

    def error(self, text: str) -> None:
        """Drop the message."""

    warning = info = error


@pytest.fixture(scope="module")
def week_lake(sim_week: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """The simulated week ingested into a lake: (lake root, days by vehicle)."""
    home = tmp_path_factory.mktemp("week_lake")
    found = days_with_data(sim_week[0], home)
    ingest_vehicle_days(sim_week[0], home, dict(found), run_id="t", log=Quiet())
    return home / "lake", dict(found)
