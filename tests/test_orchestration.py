"""Schedule and sensor behaviour: which shard-day runs they request, for which vehicles, once each."""

from __future__ import annotations

import os
from datetime import date, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg

from assets.partitions import VEHICLE
from assets.sensors import run_requests_for
from pipelines.fleet import shard_runs
from pipelines.landing import fingerprint_landing, plan_landing
from pipelines.shards import shard_key, shard_of

RANGE_START = "dagster/asset_partition_range_start"
RANGE_END = "dagster/asset_partition_range_end"
# leaf01, leaf08 and leaf10 share shard s12 of 16; leaf02 is in s05 (pipelines.shards, BLAKE2b).
S01 = shard_key(shard_of("leaf01"))


def _vehicles(request: dg.RunRequest) -> dict[str, list[str]]:
    """The vehicle filter each per-day asset receives from a request's run config."""
    ops = request.run_config["ops"]
    return {name: op["config"]["vehicles"] for name, op in ops.items()}


def _touch(path: Path, text: str = "x", mtime: float | None = None) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    if mtime is not None:
        os.utime(path, (mtime, mtime))


def _days_from_names(vehicle_id: str, files: list[str]) -> list[date]:
    # Stands in for the ingest file index: the simulator names files <vehicle>_<YYYY-MM-DD>.*
    return [date.fromisoformat(f.split("_")[1][:10]) for f in files]


def test_plan_requests_new_days_once_and_again_on_change(tmp_path: Path) -> None:
    _touch(tmp_path / "leaf01" / "leaf01_2013-01-07.log.gz", mtime=1_000)
    _touch(tmp_path / "leaf01" / "leaf01_2013-01-08.log.gz", mtime=1_000)
    _touch(tmp_path / "leaf01" / "vehicle.toml")

    first = plan_landing(fingerprint_landing(tmp_path, ["leaf01"]), {}, set(), _days_from_names)
    assert first.new_vehicles == ["leaf01"]
    assert first.days == {"leaf01": [date(2013, 1, 7), date(2013, 1, 8)]}
    [request] = run_requests_for(first)
    assert request.tags[RANGE_START] == f"2013-01-06|{S01}"  # the day before: its trip may run on
    assert request.tags[RANGE_END] == f"2013-01-08|{S01}"
    assert _vehicles(request) == {n: ["leaf01"] for n in ("telemetry_1hz", "trips", "segments")}

    again = plan_landing(
        fingerprint_landing(tmp_path, ["leaf01"]), first.cursor, {"leaf01"}, _days_from_names
    )
    assert again.new_vehicles == [] and again.days == {} and run_requests_for(again) == []

    _touch(tmp_path / "leaf01" / "leaf01_2013-01-09.log.gz", mtime=2_000)
    _touch(tmp_path / "leaf01" / "leaf01_2013-01-07.log.gz", "re-uploaded", mtime=2_000)
    third = plan_landing(
        fingerprint_landing(tmp_path, ["leaf01"]), again.cursor, {"leaf01"}, _days_from_names
    )
    assert third.days == {"leaf01": [date(2013, 1, 7), date(2013, 1, 9)]}
    assert run_requests_for(third)[0].tags[RANGE_START] == f"2013-01-06|{S01}"
    [rerun] = run_requests_for(third)
    assert rerun.run_key != request.run_key
    # The same change seen by a repeated tick gets the same run key: Dagster launches it once.
    assert run_requests_for(third)[0].run_key == rerun.run_key


def test_daily_schedule_requests_yesterday_for_every_shard_with_vehicles() -> None:
    from assets.definitions import defs

    schedule = defs.get_schedule_def("daily_vehicle_days")
    with dg.instance_for_test() as instance:
        # Three vehicles in two shards: two runs, each for every vehicle of its shard (empty filter).
        instance.add_dynamic_partitions(VEHICLE, ["leaf10", "leaf02", "leaf01"])
        tick = datetime(2014, 3, 10, 4, 0, tzinfo=ZoneInfo("Europe/Brussels"))
        context = dg.build_schedule_context(instance=instance, scheduled_execution_time=tick)
        requests = list(schedule.evaluate_tick(context).run_requests or [])
    assert [r.tags[RANGE_END] for r in requests] == ["2014-03-09|s05", "2014-03-09|s12"]
    assert [r.tags[RANGE_START] for r in requests] == ["2014-03-08|s05", "2014-03-08|s12"]
    assert [r.tags["ev_energy/vehicles"] for r in requests] == ["1", "2"]
    assert all(v == [] for r in requests for v in _vehicles(r).values())
    assert len({r.run_key for r in requests}) == 2


def test_daily_schedule_skips_without_vehicles() -> None:
    from assets.definitions import defs

    schedule = defs.get_schedule_def("daily_vehicle_days")
    with dg.instance_for_test() as instance:
        context = dg.build_schedule_context(
            instance=instance, scheduled_execution_time=datetime(2014, 3, 10, 4, tzinfo=ZoneInfo("UTC"))
        )
        result = schedule.evaluate_tick(context)
    assert not result.run_requests and result.skip_message


def _evaluate_sensor(instance: dg.DagsterInstance, landing: Path, home: Path, cursor: str | None):
    from assets.definitions import defs
    from assets.resources import build_resources

    sensor = defs.get_sensor_def("landing_files")
    context = dg.build_sensor_context(
        instance=instance, cursor=cursor, resources=build_resources(landing, home)
    )
    return sensor.evaluate_tick(context)


def _data_days(folder: Path) -> list[date]:
    """Days with a non-empty CAN log in a simulated vehicle folder (empty uploads have no time span)."""
    return sorted(
        date.fromisoformat(p.name.split("_")[1][:10]) for p in folder.glob("*.log.gz") if p.stat().st_size > 0
    )


def test_landing_sensor_registers_the_vehicle_and_requests_each_new_day_once(
    sim_week: tuple[Path, Path], tmp_path: Path
) -> None:
    import shutil

    source, _ = sim_week
    days = _data_days(source / "leaf01")
    assert len(days) >= 4, "the simulated week should drive on at least four days"
    early, late = days[:-2], days[-1]
    landing = tmp_path / "landing"
    (landing / "leaf01").mkdir(parents=True)
    for path in (source / "leaf01").iterdir():
        if path.name == "vehicle.toml" or any(d.isoformat() in path.name for d in early):
            shutil.copy2(path, landing / "leaf01" / path.name)
    home = tmp_path / "home"

    with dg.instance_for_test() as instance:
        first = _evaluate_sensor(instance, landing, home, None)
        [add] = first.dynamic_partitions_requests
        assert list(add.partition_keys) == ["leaf01"]
        [run] = first.run_requests
        # A trip past midnight makes the last file touch the next day too: the run covers that day.
        assert run.tags[RANGE_START] == f"{early[0] - timedelta(days=1)}|{S01}"
        assert run.tags[RANGE_END] in (f"{early[-1]}|{S01}", f"{early[-1] + timedelta(days=1)}|{S01}")
        assert _vehicles(run)["telemetry_1hz"] == ["leaf01"]
        instance.add_dynamic_partitions(VEHICLE, ["leaf01"])

        second = _evaluate_sensor(instance, landing, home, first.cursor)
        assert not second.run_requests and not second.dynamic_partitions_requests

        for path in (source / "leaf01").iterdir():
            if late.isoformat() in path.name:
                shutil.copy2(path, landing / "leaf01" / path.name)
        third = _evaluate_sensor(instance, landing, home, second.cursor)
        [new] = third.run_requests
        assert new.tags[RANGE_START] == f"{late - timedelta(days=1)}|{S01}"
        assert _evaluate_sensor(instance, landing, home, third.cursor).run_requests == []


def test_changed_files_group_into_one_run_per_shard_and_span() -> None:
    """Vehicles of one shard whose windows overlap or touch share a run; another shard, or a span days
    away, is a run of its own; the run names exactly the vehicles whose files changed."""
    d = date(2014, 3, 1)
    windows = {
        "leaf01": (d, d + timedelta(days=1)),  # s12
        "leaf08": (d + timedelta(days=2), d + timedelta(days=2)),  # s12, adjacent: merged
        "leaf10": (d + timedelta(days=30), d + timedelta(days=31)),  # s12, a month later: its own run
        "leaf02": (d, d + timedelta(days=1)),  # s05
    }
    files = {v: {f"{v}_x.log.gz": "10:1"} for v in windows}
    runs = shard_runs(windows, files)
    assert [(r.shard, r.first, r.last, r.vehicles) for r in runs] == [
        ("s05", d, d + timedelta(days=1), ("leaf02",)),
        ("s12", d, d + timedelta(days=2), ("leaf01", "leaf08")),
        ("s12", d + timedelta(days=30), d + timedelta(days=31), ("leaf10",)),
    ]
    assert len({r.digest for r in runs}) == 3
    assert [r.digest for r in shard_runs(windows, files)] == [r.digest for r in runs]  # stable
    changed = {**files, "leaf08": {"leaf08_x.log.gz": "11:2"}}  # a re-upload: a new run key
    assert [r.digest for r in shard_runs(windows, changed)] != [r.digest for r in runs]


def test_sensor_requests_one_run_per_shard_for_the_vehicles_that_changed(tmp_path: Path) -> None:
    for vehicle_id in ("leaf01", "leaf08", "leaf02"):
        _touch(tmp_path / vehicle_id / f"{vehicle_id}_2013-01-07.log.gz", mtime=1_000)
    _touch(tmp_path / "leaf10" / "leaf10_2013-01-07.log.gz", mtime=1_000)
    vehicles = ["leaf01", "leaf02", "leaf08", "leaf10"]
    first = plan_landing(fingerprint_landing(tmp_path, vehicles), {}, set(), _days_from_names)
    # Only leaf08 (s12) and leaf02 (s05) upload again: leaf01 and leaf10 share leaf08's shard but not
    # its run.
    _touch(tmp_path / "leaf08" / "leaf08_2013-01-08.log.gz", mtime=2_000)
    _touch(tmp_path / "leaf02" / "leaf02_2013-01-08.log.gz", mtime=2_000)
    second = plan_landing(
        fingerprint_landing(tmp_path, vehicles), first.cursor, set(vehicles), _days_from_names
    )
    requests = run_requests_for(second)
    assert [(r.tags[RANGE_START], r.tags[RANGE_END]) for r in requests] == [
        ("2013-01-07|s05", "2013-01-08|s05"),
        ("2013-01-07|s12", "2013-01-08|s12"),
    ]
    assert [_vehicles(r)["trips"] for r in requests] == [["leaf02"], ["leaf08"]]
    assert [r.tags["ev_energy/files"] for r in requests] == ["1", "1"]
