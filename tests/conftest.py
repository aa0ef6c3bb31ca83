"""Shared fixtures: isolated paths for every test, small simulated landing zones with known truth, real data."""

from __future__ import annotations

import os
from datetime import date
from pathlib import Path

import pytest

from pipelines import settings

os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")
# The suite's fleets are laid out on 16 shards (leaf01, leaf08 and leaf10 share s12, leaf02 is in s05):
# the fleet scale the shards exist for; tests/lib/test_shards.py checks the default (4) itself.
os.environ.setdefault("EV_ENERGY_SHARDS", "16")

real_data = settings.real_data  # ../shared/data/<name>, else the subset vendored in tests/data


@pytest.fixture(autouse=True)
def _isolated_paths(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    """No test reads or writes the developer's data/ folder or Dagster instance."""
    root = tmp_path_factory.mktemp("env")
    monkeypatch.setenv("EV_ENERGY_LANDING", str(root / "landing"))
    monkeypatch.setenv("EV_ENERGY_HOME", str(root / "home"))
    monkeypatch.delenv("DAGSTER_HOME", raising=False)


@pytest.fixture(scope="session")
def sim_week(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """One simulated Leaf over a winter week (landing, truth): shared, read-only for tests."""
    from pipelines.simulate import simulate

    root = tmp_path_factory.mktemp("sim_week")
    landing, truth = root / "landing", root / "truth"
    simulate(
        landing, truth, vehicles=1, start=date(2013, 1, 7), end=date(2013, 1, 13), seed=7, progress=False
    )
    return landing, truth


@pytest.fixture(scope="session")
def tum_dir() -> Path:
    """The TUM i3 trips: the team's 20 in ../shared when present, else the 5 vendored ones."""
    return real_data("tum_i3")


@pytest.fixture(scope="session")
def can_samples_dir() -> Path:
    """The real (non-Leaf) Vector ASC capture."""
    return real_data("can_samples")
