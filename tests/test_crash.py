"""kill -9 during `ev-energy run` (issue 14): the published state stays whole, the next run cleans up
the killed run's leftovers (temporary files, its slot in the warehouse pool) and gives the same tables.

The long loop over random kill moments is ``bench/crash_check.py``; here one kill at a known step."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from datetime import date
from pathlib import Path

import dagster as dg
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipelines.integrity import TABLES, check_home, compare_homes
from pipelines.layout import HomeLayout

EV_ENERGY = Path(sys.executable).with_name("ev-energy")
VEHICLE_ID = "leaf01"


def _one_day(sim_week: tuple[Path, Path], dst: Path) -> Path:
    """The simulated week's first driving day, as its own landing zone."""
    landing, truth = sim_week
    first = min(pq.read_table(truth / "trips.parquet", columns=["start_ts"]).column("start_ts").to_pylist())
    day = first.date().isoformat()
    (dst / VEHICLE_ID).mkdir(parents=True)
    for path in (landing / VEHICLE_ID).iterdir():
        if path.name == "vehicle.toml" or day in path.name:
            shutil.copy2(path, dst / VEHICLE_ID / path.name)
    return dst


def _cmd(landing: Path, home: Path) -> list[str]:
    return [str(EV_ENERGY), "run", "--landing", str(landing), "--home", str(home)]


def _run(landing: Path, home: Path) -> subprocess.CompletedProcess:
    # A run that waited forever on the killed run's concurrency slot fails here, not hangs the suite.
    proc = subprocess.run(_cmd(landing, home), capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "Traceback" not in proc.stdout + proc.stderr
    return proc


def _kill_when(landing: Path, home: Path, marker: str) -> None:
    """Start a run and SIGKILL its process group once its (line-buffered) log shows ``marker``."""
    logs = HomeLayout(home).logs_dir
    before = set(logs.glob("run-*.log"))
    proc = subprocess.Popen(
        _cmd(landing, home),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            new = set(logs.glob("run-*.log")) - before
            if new and marker in next(iter(new)).read_text():
                break
            time.sleep(0.05)
        assert proc.poll() is None, f"the run ended before {marker!r}"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def test_kill_during_the_sql_loses_nothing_and_the_rerun_cleans_up(
    sim_week: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The runs inherit the environment: the autouse fixture took DAGSTER_HOME out (instance under HOME).
    monkeypatch.setenv("EV_ENERGY_START_DATE", "2013-01-01")
    landing = _one_day(sim_week, tmp_path / "landing")
    home, first = tmp_path / "home", tmp_path / "first"
    _run(landing, home)
    shutil.copytree(home, first, ignore=shutil.ignore_patterns(".dagster"))
    trips_before = check_home(home).trips
    assert trips_before

    # Killed inside the trips step: it holds the one slot of the warehouse pool.
    _kill_when(landing, home, "trips STEP_START")
    state = check_home(home)
    assert state.whole, state.corruptions
    assert state.trips == trips_before  # the previous publish, complete
    # What a kill between a temporary file's creation and its rename leaves (the process is gone).
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    pid = int(dead.stdout)
    partition = next(HomeLayout(home).lake.telemetry_root.rglob("part.parquet"))
    staging = HomeLayout(home).lake_staging / f"{pid}.k1ll3d" / "2013-01-01" / "s00"
    staging.mkdir(parents=True)
    (staging / "v.json").write_text("{}")  # a killed stage's staged vehicle-day
    leftovers = [
        partition.with_name(f".part.parquet.{pid}.abc123.tmp"),
        HomeLayout(home).warehouse.with_name(f".warehouse.duckdb.tmp-{pid}"),
        HomeLayout(home).published_dir / f".coefficients.csv.{pid}.x_y9.tmp",
    ]
    for path in leftovers:
        path.write_bytes(b"PAR1 cut short")
    assert len(check_home(home).temporaries) == 3

    proc = _run(landing, home)
    assert "its process died" in proc.stdout
    after = check_home(home)
    assert after.whole and after.temporaries == [] and not any(p.exists() for p in leftovers)
    assert not staging.parent.parent.exists()  # swept by the next telemetry stage
    assert all(d == 0 for _, _, d in compare_homes(first, home, TABLES).values())
    with dg.DagsterInstance.from_config(str(HomeLayout(home).dagster_home)) as instance:
        statuses = [r.status for r in instance.get_runs()]
        assert statuses.count(dg.DagsterRunStatus.FAILURE) == 1  # the killed one, marked
        assert all(s in (dg.DagsterRunStatus.SUCCESS, dg.DagsterRunStatus.FAILURE) for s in statuses)


def test_check_home_finds_a_cut_parquet_and_a_half_csv(tmp_path: Path) -> None:
    layout = HomeLayout(tmp_path)
    part = layout.lake.shard_day(date(2013, 1, 1), "s00")
    part.parent.mkdir(parents=True)
    pq.write_table(pa.table({"x": list(range(1000))}), part)
    layout.published_dir.mkdir()
    (layout.published_dir / "coefficients.csv").write_text("a,b\n1,2\n")
    assert check_home(tmp_path).whole
    part.write_bytes(part.read_bytes()[:-100])
    (layout.published_dir / "coefficients.csv").write_text("a,b\n1,2\n3,")
    state = check_home(tmp_path)
    assert set(state.corruptions) == {str(part), str(layout.published_dir / "coefficients.csv")}


OWNER = """
import os, sys, time
from pipelines.workers import shared_pool
pool = shared_pool(2)
# two tasks that overlap, so both workers start
list(pool.map(time.sleep, [0.5, 0.5]))
print(" ".join(str(pid) for pid in pool._processes), flush=True)
time.sleep(600)
"""


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads process states from /proc")
def test_ingest_workers_end_when_their_run_is_killed_alone() -> None:
    # SIGKILL to the run's process only (the OOM killer's way), not its group: its pool workers must
    # not wait for tasks forever.
    owner = subprocess.Popen([sys.executable, "-c", OWNER], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(p) for p in owner.stdout.readline().split()]
        assert len(workers) == 2 and all(_running(p) for p in workers)
        owner.kill()
        owner.wait()
        deadline = time.monotonic() + 30
        while any(_running(p) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_running(p) for p in workers), f"workers {workers} outlived their run"
    finally:
        owner.kill()
