"""Analysts query the published warehouse while `ev-energy run` follows new uploads (issue 14): neither
side fails, and every query sees one whole published version. The long loop: bench/readers_check.py."""

from __future__ import annotations

import shutil
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg
import pyarrow.parquet as pq
import pytest

from assets.runner import run_pipeline
from pipelines.layout import HomeLayout

from .reader_proc import start, stop

VEHICLE_ID = "leaf01"


def _upload(sim_week: tuple[Path, Path], landing: Path, n_days: int) -> None:
    """Copy the first ``n_days`` driving days of the simulated week into the landing zone."""
    src, truth = sim_week
    starts = pq.read_table(truth / "trips.parquet", columns=["start_ts"]).column("start_ts").to_pylist()
    days = sorted({ts.astimezone(ZoneInfo("Europe/Brussels")).date().isoformat() for ts in starts})[:n_days]
    (landing / VEHICLE_ID).mkdir(parents=True, exist_ok=True)
    for path in (src / VEHICLE_ID).iterdir():
        if path.name == "vehicle.toml" or any(d in path.name for d in days):
            shutil.copy2(path, landing / VEHICLE_ID / path.name)


def test_readers_during_runs_over_a_growing_landing(
    sim_week: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("EV_ENERGY_START_DATE", "2013-01-01")
    landing, home = tmp_path / "landing", tmp_path / "home"
    _upload(sim_week, landing, 1)
    with dg.instance_for_test() as instance:
        assert run_pipeline(landing, home, instance=instance).success
        published = HomeLayout(home).warehouse
        readers = {mode: start(published, mode) for mode in ("held", "fresh")}
        try:
            _upload(sim_week, landing, 2)  # a new day arrives; the run follows it, then refits
            outcome = run_pipeline(landing, home, instance=instance)
        finally:
            results = {mode: stop(proc) for mode, proc in readers.items()}
    assert outcome.success  # the writer never waited on, nor failed for, the readers
    assert results["held"]["errors"] == [] and results["fresh"]["errors"] == []
    held, fresh = results["held"]["states"], results["fresh"]["states"]
    assert held and len({tuple(s) for s in held}) == 1  # the connection kept the version it opened
    # Each published version (its published_at) has one content: no query saw a half-written copy.
    contents: dict[str, set[tuple]] = {}
    for s in fresh:
        contents.setdefault(s[0], set()).add(tuple(s[1:]))
    assert all(len(c) == 1 for c in contents.values())
    assert len(contents) >= 2 and fresh[0] == held[0]  # it saw the new versions, starting from the old
    assert [s[0] for s in fresh] == sorted(s[0] for s in fresh)
    assert fresh[-1][1] > fresh[0][1]  # more trips at the end
