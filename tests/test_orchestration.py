"""Schedule and sensor behaviour: which runs they request, once each."""

from __future__ import annotations

import os
from datetime import date, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg

from assets.partitions import VEHICLE
from assets.sensors import run_requests_for
from pipelines.landing import fingerprint_landing, plan_landing

RANGE_START = "dagster/asset_partition_range_start"
RANGE_END = "dagster/asset_partition_range_end"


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
    assert request.tags[RANGE_START] == "2013-01-06|leaf01"  # the day before: its trip may run on
    assert request.tags[RANGE_END] == "2013-01-08|leaf01"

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
    assert run_requests_for(third)[0].tags[RANGE_START] == "2013-01-06|leaf01"
    [rerun] = run_requests_for(third)
    assert rerun.run_key != request.run_key
    # The same change seen by a repeated tick gets the same run key: Dagster launches it once.
    assert run_requests_for(third)[0].run_key == rerun.run_key


def test_daily_schedule_requests_yesterday_for_every_vehicle() -> None:
    from assets.definitions import defs

    schedule = defs.get_schedule_def("daily_vehicle_days")
    with dg.instance_for_test() as instance:
        instance.add_dynamic_partitions(VEHICLE, ["leaf02", "leaf01"])
        tick = datetime(2014, 3, 10, 4, 0, tzinfo=ZoneInfo("Europe/Brussels"))
        context = dg.build_schedule_context(instance=instance, scheduled_execution_time=tick)
        requests = list(schedule.evaluate_tick(context).run_requests or [])
    assert [r.tags[RANGE_END] for r in requests] == ["2014-03-09|leaf01", "2014-03-09|leaf02"]
    assert [r.tags[RANGE_START] for r in requests] == ["2014-03-08|leaf01", "2014-03-08|leaf02"]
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
        assert run.tags[RANGE_START] == f"{early[0] - timedelta(days=1)}|leaf01"
        assert run.tags[RANGE_END] in (f"{early[-1]}|leaf01", f"{early[-1] + timedelta(days=1)}|leaf01")
        instance.add_dynamic_partitions(VEHICLE, ["leaf01"])

        second = _evaluate_sensor(instance, landing, home, first.cursor)
        assert not second.run_requests and not second.dynamic_partitions_requests

        for path in (source / "leaf01").iterdir():
            if late.isoformat() in path.name:
                shutil.copy2(path, landing / "leaf01" / path.name)
        third = _evaluate_sensor(instance, landing, home, second.cursor)
        [new] = third.run_requests
        assert new.tags[RANGE_START] == f"{late - timedelta(days=1)}|leaf01"
        assert _evaluate_sensor(instance, landing, home, third.cursor).run_requests == []
