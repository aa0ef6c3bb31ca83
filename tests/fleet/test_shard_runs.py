"""Shard-day runs on a small simulated fleet: a filtered run touches only its vehicles, a rerun
replaces, every processed vehicle-day gets its ``vehicle_days`` row with the right status, and
``ev-energy run --vehicle V`` backfills V in one run."""

from __future__ import annotations

import shutil
from datetime import date
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg
import duckdb
import pyarrow.parquet as pq
import pytest
from ingest.leafgen import corrupt_crc

from assets.partitions import VEHICLE_TAG, partition_range_tags, vehicle_filter_config
from assets.resources import build_resources
from assets.telemetry import QUARANTINE_CHECK, telemetry_1hz
from assets.trips import segments, trips
from pipelines.fleet import days_of_run, select_vehicle_days
from pipelines.ingest.lake import vehicle_rows
from pipelines.layout import LakeLayout
from pipelines.shards import shard_key, shard_of

# leaf01, leaf08 and leaf10 share a shard (s12 of 16); leaf02 is in s05.
SHARD = shard_key(shard_of("leaf01"))
assert (
    shard_key(shard_of("leaf08")) == shard_key(shard_of("leaf10")) == SHARD != shard_key(shard_of("leaf02"))
)


def _driving_days(truth: Path, n: int) -> list[date]:
    starts = pq.read_table(truth / "trips.parquet", columns=["start_ts"]).column("start_ts").to_pylist()
    return sorted({ts.astimezone(ZoneInfo("Europe/Brussels")).date() for ts in starts})[:n]


def _copy_vehicle(src: Path, dst: Path, as_id: str, days: list[date]) -> None:
    """The simulated leaf01's uploads of ``days`` as vehicle ``as_id`` (copies; its id is its folder)."""
    (dst / as_id).mkdir(parents=True)
    for path in (src / "leaf01").iterdir():
        if path.name == "vehicle.toml" or any(d.isoformat() in path.name for d in days):
            shutil.copy2(path, dst / as_id / path.name)


@pytest.fixture
def fleet(sim_week: tuple[Path, Path], tmp_path: Path) -> tuple[Path, list[date]]:
    """Two vehicles of one shard (leaf01, leaf08) and one of another (leaf02), two driving days each."""
    landing, truth = sim_week
    days = _driving_days(truth, 2)
    for vehicle_id in ("leaf01", "leaf08", "leaf02"):
        _copy_vehicle(landing, tmp_path / "landing", vehicle_id, days)
    return tmp_path / "landing", days


def _run(
    instance: dg.DagsterInstance, landing: Path, home: Path, first: date, last: date, vehicles: list[str]
) -> dg.ExecuteInProcessResult:
    return dg.materialize(
        [telemetry_1hz, trips, segments],
        instance=instance,
        resources=build_resources(landing, home),
        tags=partition_range_tags(SHARD, first, last),
        run_config=vehicle_filter_config(vehicles),
        raise_on_error=False,
    )


def _rows(home: Path, sql: str) -> list[tuple]:
    with duckdb.connect(str(home / ".build" / "warehouse.duckdb"), read_only=True) as con:
        return con.execute(sql).fetchall()


def test_a_filtered_run_touches_only_its_vehicles_and_a_rerun_replaces(
    fleet: tuple[Path, list[date]], tmp_path: Path
) -> None:
    landing, days = fleet
    home = tmp_path / "home"
    with dg.instance_for_test() as instance:
        whole = _run(instance, landing, home, days[0], days[-1], [])
        assert whole.success
        # An empty filter is every vehicle of the shard, and only of the shard: leaf02 is elsewhere.
        assert {r[0] for r in _rows(home, "SELECT DISTINCT vehicle_id FROM trips")} == {"leaf01", "leaf08"}
        trips_before = _rows(home, "SELECT * FROM trips ORDER BY trip_id")
        segments_before = _rows(home, "SELECT * FROM segments ORDER BY ALL")
        leaf08_days = _rows(home, "SELECT * FROM vehicle_days WHERE vehicle_id = 'leaf08' ORDER BY date")
        shard_day = LakeLayout(home / "lake").partition("leaf08", days[0])  # leaf01's object too
        leaf08_rows = vehicle_rows(shard_day, "leaf08")
        assert len(leaf08_rows) and len(vehicle_rows(shard_day, "leaf01"))

        again = _run(instance, landing, home, days[0], days[-1], ["leaf01"])
        assert again.success
        # leaf08's rows were not touched: its vehicle_days rows still name the first run.
        assert (
            _rows(home, "SELECT * FROM vehicle_days WHERE vehicle_id = 'leaf08' ORDER BY date") == leaf08_days
        )
        assert {r[-3] for r in leaf08_days} == {whole.run_id}
        # The shard-day object was rewritten for leaf01, with leaf08's rows carried over as they were.
        assert vehicle_rows(shard_day, "leaf08").equals(leaf08_rows)
        # leaf01's were replaced by the second run, not added to: the same trips, once each.
        assert _rows(home, "SELECT DISTINCT run_id FROM vehicle_days WHERE vehicle_id = 'leaf01'") == [
            (again.run_id,)
        ]
        assert _rows(home, "SELECT * FROM trips ORDER BY trip_id") == trips_before
        assert _rows(home, "SELECT * FROM segments ORDER BY ALL") == segments_before
        [(n, distinct)] = _rows(home, "SELECT count(*), count(DISTINCT (vehicle_id, date)) FROM vehicle_days")
        assert n == distinct >= 2 * len(days)


def test_vehicle_days_record_ok_quarantined_empty_and_refused(
    fleet: tuple[Path, list[date]], tmp_path: Path
) -> None:
    landing, (good, bad) = fleet
    shutil.rmtree(landing / "leaf02")
    corrupt_crc(landing / "leaf08" / f"leaf01_{bad.isoformat()}.log.gz")
    (landing / "leaf10").mkdir()
    (landing / "leaf10" / "vehicle.toml").write_text('timezone = "Mars/Olympus"\n')
    home = tmp_path / "home"
    with dg.instance_for_test() as instance:
        assert _run(instance, landing, home, good, bad, []).success
        # leaf01's second day is deleted from the landing zone: the next run rebuilds it empty.
        for path in (landing / "leaf01").glob(f"*{bad.isoformat()}*"):
            path.unlink()
        result = _run(instance, landing, home, good, bad, ["leaf01", "leaf10"])
        assert result.success
        [check] = [e for e in result.get_asset_check_evaluations() if e.check_name == QUARANTINE_CHECK]
        events = result.get_asset_materialization_events()
    # Dagster copies a run's metadata onto each partition's event: the telemetry's is a summary whose
    # size does not grow with the run's days, and no event carries the SQL rule (the definition does).
    telemetry = [e.materialization.metadata for e in events if e.asset_key == dg.AssetKey("telemetry_1hz")]
    assert len(telemetry) >= 2
    for metadata in telemetry:
        flagged = metadata["flagged_share"].value
        assert flagged["vehicle_days"] == 1 and 0 <= flagged["max_share"] <= 1  # leaf01's good day alone
        assert len(flagged["most_flagged"]) <= 10
    assert not any("rule" in e.materialization.metadata for e in events)
    rows = {
        (v, d): (status, reason, n, files, fp is not None)
        for v, d, status, reason, n, files, fp in _rows(
            home, "SELECT vehicle_id, date, status, reason, rows, files, files_fingerprint FROM vehicle_days"
        )
    }
    assert rows[("leaf01", good)][0] == "ok" and rows[("leaf01", good)][2] > 1000
    assert rows[("leaf01", good)][3] >= 1 and rows[("leaf01", good)][4]
    assert rows[("leaf01", bad)] == ("empty", "no data in the uploads for this day", 0, 0, False)
    assert rows[("leaf08", good)][0] == "ok"
    status, reason, n, _, _ = rows[("leaf08", bad)]
    assert status == "quarantined" and "crc_pass_rate" in reason and n > 0
    for day in (good, bad):
        status, reason, n, _, _ = rows[("leaf10", day)]
        assert status == "refused" and "Mars/Olympus" in reason and n == 0
    # The second run's check names the vehicle it could not read; leaf08's quarantine is the first run's.
    assert not check.passed
    assert check.metadata["vehicles_refused"].value == {"leaf10": [good.isoformat(), bad.isoformat()]}
    assert check.metadata["vehicles_quarantined"].value == {}
    # The day's trips are gone with its upload.
    assert _rows(home, f"SELECT count(*) FROM trips WHERE vehicle_id = 'leaf01' AND date = '{bad}'") == [(0,)]


def test_a_filter_outside_the_runs_shards_or_without_a_folder_is_refused_by_name(
    fleet: tuple[Path, list[date]], tmp_path: Path
) -> None:
    landing, days = fleet
    with pytest.raises(ValueError, match=r"leaf02 \(shard s05\), outside this run's shards s12"):
        select_vehicle_days(landing, tmp_path, {SHARD: days}, ["leaf02"])
    with pytest.raises(FileNotFoundError, match="no vehicle folder leaf10"):
        select_vehicle_days(landing, tmp_path, {SHARD: days}, ["leaf10"])
    picked = select_vehicle_days(landing, tmp_path, {SHARD: days}, [])
    assert sorted(picked.days) == ["leaf01", "leaf08"] and picked.days["leaf01"] == days


def test_backfill_one_vehicle_is_one_run_over_its_shard(
    fleet: tuple[Path, list[date]], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipelines.cli import main

    monkeypatch.setenv("EV_ENERGY_START_DATE", "2013-01-01")
    landing, days = fleet
    home = tmp_path / "home"
    args = ["run", "--landing", str(landing), "--home", str(home), "--vehicle", "leaf08"]
    assert main([*args, "--start", days[0].isoformat(), "--end", days[-1].isoformat()]) == 0
    with dg.DagsterInstance.from_config(str(home / ".dagster")) as instance:
        [run] = [r for r in instance.get_runs() if r.job_name == "vehicle_days"]
        assert run.tags[VEHICLE_TAG] == "leaf08"
        assert run.tags["dagster/asset_partition_range_start"] == f"{days[0]}|{SHARD}"
        assert run.tags["dagster/asset_partition_range_end"] == f"{days[-1]}|{SHARD}"
        assert run.run_config["ops"]["telemetry_1hz"]["config"]["vehicles"] == ["leaf08"]
        n_days = (days[-1] - days[0]).days + 1
        records = instance.fetch_materializations(dg.AssetKey("trips"), limit=100).records
        assert len(records) == n_days  # one shard-day partition per day, never one per vehicle
    assert {r[0] for r in _rows(home, "SELECT DISTINCT vehicle_id FROM vehicle_days")} == {"leaf08"}
    assert {r[0] for r in _rows(home, "SELECT DISTINCT vehicle_id FROM trips")} == {"leaf08"}


def test_the_warehouse_stages_take_the_runs_vehicle_days_from_its_telemetry_stage(
    fleet: tuple[Path, list[date]], tmp_path: Path
) -> None:
    # The landing zone is scanned once per run: trips and segments read what the telemetry stage
    # recorded under the run's id, and scan only when the run recorded nothing (a re-execution).
    landing, days = fleet
    with dg.instance_for_test() as instance:
        run_id = _run(instance, landing, tmp_path / "home", days[0], days[-1], []).run_id
    home = tmp_path / "home"
    selected = select_vehicle_days(landing, home, {SHARD: days}, []).days
    assert sorted(selected) == ["leaf01", "leaf08"]  # the run succeeded: its vehicles have trips
    gone = tmp_path / "moved_away"
    landing.rename(gone)  # a rescan would now find no vehicle at all
    assert days_of_run(landing, home, {SHARD: days}, [], run_id) == selected
    assert {r[0] for r in _rows(home, "SELECT DISTINCT vehicle_id FROM trips")} == set(selected)
    assert days_of_run(landing, home, {SHARD: days}, [], "another-run") == {}
    assert days_of_run(gone, home, {SHARD: days}, [], "another-run") == selected


def test_the_trips_and_segments_rules_are_on_their_definitions() -> None:
    """The SQL that builds each table is shown on its asset's page, whole."""
    from assets.trips import segments, trips
    from pipelines.warehouse.sql import load_sql

    for asset, table in ((trips, "trips"), (segments, "segments")):
        rule = asset.metadata_by_key[dg.AssetKey(table)]["rule"]
        assert load_sql(table).strip() in rule.value
