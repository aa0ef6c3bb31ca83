"""Fixtures: a lake holding the synthetic scenario, and a Warehouse over a temporary HOME."""

from __future__ import annotations

from pathlib import Path

import pytest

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
