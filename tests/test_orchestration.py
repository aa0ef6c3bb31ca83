"""Schedule and sensor behaviour: which runs they request, once each."""

from __future__ import annotations

import os
from datetime import date, datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg

from pipelines.partitions import VEHICLE
from pipelines.sensors import fingerprint_landing, plan_landing, run_requests_for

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
    assert request.tags[RANGE_START] == "2013-01-07|leaf01"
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
    [rerun] = run_requests_for(third)
    assert rerun.run_key != request.run_key
    # The same change seen by a repeated tick gets the same run key: Dagster launches it once.
    assert run_requests_for(third)[0].run_key == rerun.run_key


def test_daily_schedule_requests_yesterday_for_every_vehicle() -> None:
    from pipelines.definitions import defs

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
    from pipelines.definitions import defs

    schedule = defs.get_schedule_def("daily_vehicle_days")
    with dg.instance_for_test() as instance:
        context = dg.build_schedule_context(
            instance=instance, scheduled_execution_time=datetime(2014, 3, 10, 4, tzinfo=ZoneInfo("UTC"))
        )
        result = schedule.evaluate_tick(context)
    assert not result.run_requests and result.skip_message
