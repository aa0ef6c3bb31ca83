"""`ev-energy run`: its summary, its exit status (issue 12), its log, and what the landing sensor makes
of the files it ingested (issue 15)."""

from __future__ import annotations

import os
import shutil
import uuid
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import date
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg
import pyarrow.parquet as pq
import pytest
from ingest.leafgen import corrupt_crc

from assets.runner import IngestWatch, hold_instance_databases, instance_for_run
from pipelines.cli import main
from pipelines.landing import RefusedDays
from pipelines.runlog import RunSummary, refused_file, warning_kind
from pipelines.storage import HeldSqliteFiles

VEHICLE_ID = "leaf01"


def test_warning_kinds_group_the_same_problem_on_other_days_and_lines() -> None:
    a = "leaf01 2013-01-05: warning: leaf01_2013-01-05.log.gz:812: CRC mismatch on 0x1DB (got 3A)"
    b = "leaf01 2013-02-11: warning: leaf01_2013-02-11.log.gz:17: CRC mismatch on 0x1DB (got 07)"
    assert warning_kind(a) == warning_kind(b) == "CRC mismatch on N (got N)"
    assert refused_file(a) is None
    err = "leaf01 2013-04-14: error: leaf01_2013-04-14.nmea: not NMEA: no $GP sentence"
    assert refused_file(err) == "leaf01/leaf01_2013-04-14.nmea: not NMEA: no $GP sentence"


def test_files_the_landing_index_refused_are_grouped_by_why_in_the_summary(tmp_path: Path) -> None:
    summary = RunSummary(name="run-x", log_path=tmp_path / "run-x.log", vehicles=["leaf01"], runs=["r1"])
    for name in ("leaf01_2013-04-14.log.gz", "leaf01_2013-04-14.nmea"):
        refusal = RefusedDays(
            "leaf01", None, f"file {name} refused: empty file or unreadable gzip", file=name
        )
        summary.refused.append(refusal.summary_line())
    folder = RefusedDays("bad name!", None, "not a vehicle id")
    summary.refused.append(folder.summary_line())
    assert summary.refused[0] == "leaf01/leaf01_2013-04-14.log.gz: empty file or unreadable gzip"
    lines = summary.lines()
    assert "  inputs refused:   3" in lines
    assert "         2  empty file or unreadable gzip (leaf01/leaf01_2013-04-14.log.gz, …)" in lines


def test_summary_is_short_however_many_warnings(tmp_path: Path) -> None:
    summary = RunSummary(name="run-x", log_path=tmp_path / "run-x.log", vehicles=["leaf01"], runs=["r1"])
    summary.days_with_data = 3
    for day in range(1, 29):
        summary.add_warning(f"leaf01 2013-01-{day:02d}: warning: f_{day}.log:{day}: kind {day % 3} here")
        summary.add_error(f"leaf01 2013-01-{day:02d}: error: bad_{day}.log: truncated gzip")
    lines = summary.lines()
    assert summary.success and summary.days_ok == 3
    assert summary.warnings == Counter({"kind N here": 28})
    # Refused files are grouped by reason: one line for 28 files that failed the same way.
    assert len(summary.refused) == 28
    assert [ln for ln in lines if "truncated gzip" in ln] == [
        "        28  truncated gzip (leaf01/bad_1.log, …)"
    ]
    assert len(lines) < 25
    assert str(tmp_path / "run-x.log") in lines[-1]
    summary.failures.append("trips (run r1): boom")
    assert not summary.success and "FAILED" in summary.lines()[0] and "boom" in summary.markdown()


def small_landing(sim_week: tuple[Path, Path], dst: Path, n_days: int = 2) -> tuple[Path, list[date]]:
    """The first ``n_days`` driving days of the simulated week (copies, mtimes kept)."""
    landing, truth = sim_week
    starts = pq.read_table(truth / "trips.parquet", columns=["start_ts"]).column("start_ts").to_pylist()
    days = sorted({ts.astimezone(ZoneInfo("Europe/Brussels")).date() for ts in starts})[:n_days]
    (dst / VEHICLE_ID).mkdir(parents=True)
    for path in (landing / VEHICLE_ID).iterdir():
        if path.name == "vehicle.toml" or any(d.isoformat() in path.name for d in days):
            shutil.copy2(path, dst / VEHICLE_ID / path.name)
    return dst, days


def _evaluate_sensor(instance: dg.DagsterInstance, landing: Path, home: Path, cursor: str | None = None):
    from assets.definitions import defs
    from assets.resources import build_resources

    sensor = defs.get_sensor_def("landing_files")
    context = dg.build_sensor_context(
        instance=instance, cursor=cursor, resources=build_resources(landing, home)
    )
    return sensor.evaluate_tick(context)


@pytest.fixture
def start_2013(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("EV_ENERGY_START_DATE", "2013-01-01")


def test_a_quarantined_day_exits_0_with_a_summary_and_the_sensor_requests_nothing(
    sim_week: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], start_2013: None
) -> None:
    landing, (_good, bad) = small_landing(sim_week, tmp_path / "landing")
    corrupt_crc(landing / VEHICLE_ID / f"{VEHICLE_ID}_{bad.isoformat()}.log.gz")
    home = tmp_path / "home"

    assert main(["run", "--landing", str(landing), "--home", str(home)]) == 0
    out = capsys.readouterr().out
    assert "vehicle-days ingested" in out and "succeeded" in out
    assert "vehicle-days ok:  1 of 2 with data" in out
    assert f"{VEHICLE_ID} {bad}: " in out and "crc_pass_rate" in out
    assert out.rstrip().splitlines()[-1].startswith("Fleet fits;")  # the tables come last
    assert "dagster - WARNING" not in out  # Dagster's stream only with --verbose
    [log] = (home / "logs").glob("run-*.log")
    assert str(log) in out
    text = log.read_text()
    assert "STEP_SUCCESS" in text and "crc_pass_rate" in text

    # The run went to the instance the UI opens (HOME/.dagster without DAGSTER_HOME), summary included.
    with dg.DagsterInstance.from_config(str(home / ".dagster")) as instance:
        runs = instance.get_runs()
        assert len(runs) == 2 and all(r.status == dg.DagsterRunStatus.SUCCESS for r in runs)
        models_run = next(r for r in runs if r.job_name == "models")
        assert "1 quarantined" in models_run.tags["ev_energy/summary"]
        assert instance.get_latest_materialization_event(dg.AssetKey("coefficients")) is not None
        # One "planned" event per asset for the run's two days, not one per partition
        # (settings.DAGSTER_DEFAULTS: per partition, a two-year run spent 96 s on them).
        days_run = next(r for r in runs if r.job_name != "models")
        planned = instance.get_records_for_run(
            days_run.run_id, of_type=dg.DagsterEventType.ASSET_MATERIALIZATION_PLANNED
        ).records
        assert sorted(r.event_log_entry.dagster_event.asset_key.path[-1] for r in planned) == [
            "segments",
            "telemetry_1hz",
            "trips",
        ]
        records = instance.fetch_observations(dg.AssetKey("report"), limit=1).records
        metadata = records[0].asset_observation.metadata
        assert metadata["days_quarantined"].value == 1
        assert bad.isoformat() in metadata["run_summary"].value

        # The sensor knows those files are done: no run for them, not even with an empty cursor.
        first = _evaluate_sensor(instance, landing, home)
        assert not first.run_requests and not first.dynamic_partitions_requests
        # A re-upload of the bad day (a fixed file) is a new file: one run for that day.
        fixed = sim_week[0] / VEHICLE_ID / f"{VEHICLE_ID}_{bad.isoformat()}.log.gz"
        target = landing / VEHICLE_ID / fixed.name
        shutil.copyfile(fixed, target)
        os.utime(target, (target.stat().st_mtime + 10, target.stat().st_mtime + 10))
        again = _evaluate_sensor(instance, landing, home, first.cursor)
        [request] = again.run_requests
        assert request.tags["dagster/asset_partition_range_end"].startswith(bad.isoformat())


def test_a_failing_stage_exits_non_zero(
    sim_week: tuple[Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    start_2013: None,
) -> None:
    import assets.trips

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("the trips stage broke")

    monkeypatch.setattr(assets.trips, "build_trips_stage", broken)
    landing, _ = small_landing(sim_week, tmp_path / "landing", n_days=1)
    home = tmp_path / "home"
    assert main(["run", "--landing", str(landing), "--home", str(home)]) == 1
    out = capsys.readouterr().out
    assert "FAILED" in out and "the trips stage broke" in out
    # Nothing recorded as ingested: the sensor still offers those files.
    assert not (home / ".state" / "ingested").exists()


def test_a_vehicle_whose_only_day_is_quarantined_exits_0(
    sim_week: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], start_2013: None
) -> None:
    """Issue 12: the blocking check stops that vehicle's run, but the pipeline ran: exit 0."""
    landing, [day] = small_landing(sim_week, tmp_path / "landing", n_days=1)
    corrupt_crc(landing / VEHICLE_ID / f"{VEHICLE_ID}_{day.isoformat()}.log.gz")
    home = tmp_path / "home"
    assert main(["run", "--landing", str(landing), "--home", str(home)]) == 0
    out = capsys.readouterr().out
    assert "succeeded" in out and "vehicle-days ok:  0 of 1" in out and "quarantined:      1 days" in out
    assert (home / ".state" / "ingested" / f"{VEHICLE_ID}.json").exists()


def _staged_report(staging: Path, owner: int, day: int) -> Path:
    """A vehicle-day's report in the staging folder of process ``owner``, as the telemetry stage leaves it."""
    report = staging / f"{owner}.abc" / f"2013-01-{day:02d}" / "s00" / "leaf01.json"
    report.parent.mkdir(parents=True)
    report.write_text("{}")
    return report


@contextmanager
def _ingest_watch(tmp_path: Path, staging: Path) -> Iterator[IngestWatch]:
    """The ingest bar's counter over ``staging``, ten vehicle-days expected, none written yet."""
    from rich.progress import Progress

    with Progress(disable=True) as progress:
        task = progress.add_task("ingest", total=10)
        yield IngestWatch(progress, task, Counter({tmp_path / "none.json": 10}), staging)


def test_the_ingest_bar_counts_this_runs_staged_days_not_another_runs(tmp_path: Path) -> None:
    staging = tmp_path / "lake-staging"
    for owner, n in ((os.getpid(), 2), (os.getpid() + 1, 5)):  # this process's staging, another run's
        for i in range(n):
            _staged_report(staging, owner, i + 1)
    with _ingest_watch(tmp_path, staging) as watch:
        assert watch.count() == 2


def test_the_ingest_bar_survives_a_staged_folder_removed_while_it_counts(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The telemetry stage removes a shard-day's staged folder once written, at any moment of the walk."""
    staging = tmp_path / "lake-staging"
    report = _staged_report(staging, os.getpid(), 1)
    with _ingest_watch(tmp_path, staging) as watch:
        assert watch.count() == 1

        def gone(self: Path, pattern: str) -> Iterator[Path]:
            raise FileNotFoundError(2, "No such file or directory", str(report.parent))
            yield self

        monkeypatch.setattr(Path, "glob", gone)
        assert watch.count() == 1  # the best count so far, not an exception in the bar's thread


def test_a_run_holds_the_instance_files_open_and_releases_them(tmp_path: Path) -> None:
    @dg.asset
    def one() -> int:
        return 1

    job = dg.Definitions(assets=[one], jobs=[dg.define_asset_job("j")]).resolve_job_def("j")
    with instance_for_run(tmp_path / "home") as instance:
        history = Path(instance.root_directory) / "history"
        with HeldSqliteFiles() as held:
            job.execute_in_process(instance=instance)  # the first run creates the shared files
            run_id = str(uuid.uuid4())
            hold_instance_databases(instance, run_id, held)
            assert job.execute_in_process(instance=instance, run_id=run_id).success
            assert {"runs.db", "index.db", f"{run_id}.db"} <= {p.name for p in held.held}
            # Dagster's connection per event closed without checkpointing the run's log away.
            assert (history / "runs" / f"{run_id}.db-wal").exists()
        assert not list(history.rglob("*.db-wal"))  # released: nothing left open
        assert instance.get_run_by_id(run_id).status == dg.DagsterRunStatus.SUCCESS
