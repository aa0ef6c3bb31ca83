"""Small simulations shared by the simulator's tests (days, not years: the suite must stay fast)."""

from __future__ import annotations

from datetime import date
from pathlib import Path

import pytest

from pipelines.simulate import FaultConfig, simulate


def _run(root: Path, **kw: object) -> tuple[Path, Path, object]:
    landing, truth = root / "landing", root / "truth"
    summary = simulate(landing, truth, progress=False, **kw)
    return landing, truth, summary


@pytest.fixture(scope="session")
def clean_sim(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    """Two weeks of spring without any fault."""
    root = tmp_path_factory.mktemp("clean")
    return _run(root, start=date(2013, 4, 8), end=date(2013, 4, 21), seed=11, faults=FaultConfig.none())


@pytest.fixture(scope="session")
def faulty_sim(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, object]:
    """Two winter weeks with every fault made frequent."""
    root = tmp_path_factory.mktemp("faulty")
    cfg = FaultConfig(
        severe_trip_prob=0.2,
        near_threshold_prob=0.3,
        bad_crc_file_prob=1.0,
        corrupt_line_file_prob=1.0,
        duplicate_file_prob=1.0,
        out_of_order_file_prob=1.0,
        stuck_counter_file_prob=1.0,
        nmea_bad_checksum_file_prob=1.0,
        truncated_last_line_prob=0.5,
        empty_file_prob=1.0,
        gps_loss_prob=0.5,
    )
    return _run(root, start=date(2013, 12, 2), end=date(2013, 12, 15), seed=3, faults=cfg)
