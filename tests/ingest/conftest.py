"""Shared fixtures for the ingest tests: where the real shared data lives."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# The editable install may not map the package (its finder was built before the package had
# modules); make the repo importable regardless of how pytest was started.
_REPO = Path(__file__).resolve().parents[2]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))


def shared_root() -> Path:
    """``../shared`` next to the repo, overridable with ``EV_ENERGY_SHARED``."""
    env = os.environ.get("EV_ENERGY_SHARED")
    return Path(env) if env else Path(__file__).resolve().parents[2] / ".." / "shared"


@pytest.fixture(scope="session")
def tum_dir() -> Path:
    path = shared_root() / "data" / "tum_i3"
    if not path.is_dir():
        pytest.skip(f"shared TUM data not found at {path}")
    return path


@pytest.fixture(scope="session")
def can_samples_dir() -> Path:
    path = shared_root() / "data" / "can_samples"
    if not path.is_dir():
        pytest.skip(f"shared CAN samples not found at {path}")
    return path
