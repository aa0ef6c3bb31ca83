"""Every stage materializes through Dagster on simulated vehicle-days, and the GX check gates them."""

from __future__ import annotations

import gzip
import shutil
from datetime import date
from pathlib import Path
from zoneinfo import ZoneInfo

import dagster as dg
import duckdb
import pyarrow.parquet as pq
import pytest

from assets.partitions import shard_day_key
from assets.resources import build_resources
from assets.telemetry import EXPECTATIONS_CHECK, telemetry_1hz
from assets.trips import segments, trips
from pipelines.layout import LakeLayout
from pipelines.quality import telemetry as telemetry_quality
from pipelines.quality.quarantine import load as load_quarantine
from pipelines.shards import shard_key, shard_of

VEHICLE_ID = "leaf01"
SHARD = shard_key(shard_of(VEHICLE_ID))


def _landing_copy(src: Path, dst: Path, days: list[date]) -> Path:
    """A landing zone with only the given days of the simulated vehicle (files are copied, never moved)."""
    (dst / VEHICLE_ID).mkdir(parents=True)
    for path in (src / VEHICLE_ID).iterdir():
        if path.name == "vehicle.toml" or any(d.isoformat() in path.name for d in days):
            shutil.copy2(path, dst / VEHICLE_ID / path.name)
    return dst


def _corrupt_crc(log: Path) -> None:
    """Flip the CRC byte of every other 0x1DB frame: about 7 % of the day's frames, over the 5 % allowed."""
    with gzip.open(log, "rt") as fh:
        lines = fh.read().splitlines()
    out = []
    seen = 0
    for line in lines:
        if " 1DB#" in line and (seen := seen + 1) % 2 == 0:
            last = int(line[-2:], 16) ^ 0xFF
            line = f"{line[:-2]}{last:02X}"
        out.append(line)
    with gzip.open(log, "wt") as fh:
        fh.write("\n".join(out) + "\n")


def _materialize(landing: Path, home: Path, keys: list[str]) -> dg.ExecuteInProcessResult:
    with dg.instance_for_test() as instance:
        tags = {
            "dagster/asset_partition_range_start": keys[0],
            "dagster/asset_partition_range_end": keys[-1],
        }
        return dg.materialize(
            [telemetry_1hz, trips, segments],
            instance=instance,
            resources=build_resources(landing, home),
            tags=tags,
            raise_on_error=False,
        )


def _trip_days(home: Path) -> set[date]:
    path = home / "warehouse.duckdb"
    if not path.exists():
        return set()
    with duckdb.connect(str(path), read_only=True) as con:
        return {row[0] for row in con.execute("SELECT DISTINCT date FROM trips").fetchall()}


def _driving_days(truth: Path) -> list[date]:
    """Local days on which the simulated car starts a trip (from the truth, never from the pipeline)."""
    trips = pq.read_table(truth / "trips.parquet", columns=["start_ts"]).column("start_ts").to_pylist()
    return sorted({ts.astimezone(ZoneInfo("Europe/Brussels")).date() for ts in trips})


@pytest.fixture
def two_days(sim_week: tuple[Path, Path], tmp_path: Path) -> tuple[Path, date, date]:
    landing, truth = sim_week
    good, bad = _driving_days(truth)[:2]
    copy = _landing_copy(landing, tmp_path / "landing", [good, bad])
    _corrupt_crc(copy / VEHICLE_ID / f"{VEHICLE_ID}_{bad.isoformat()}.log.gz")
    return copy, good, bad


def test_a_run_whose_only_day_is_quarantined_succeeds(
    two_days: tuple[Path, date, date], tmp_path: Path
) -> None:
    # A quarantine is data, not a failure: the check holds, trips run, the quarantined day gives none.
    landing, _, bad = two_days
    result = _materialize(landing, tmp_path / "home", [str(shard_day_key(SHARD, bad))])
    assert result.success
    [check] = [e for e in result.get_asset_check_evaluations() if e.check_name == EXPECTATIONS_CHECK]
    assert check.passed
    assert _trip_days(tmp_path / "home") == set()


def test_check_blocks_when_the_suite_cannot_judge(
    two_days: tuple[Path, date, date], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A table-level failure (a contract column missing) would quarantine every day for a code reason:
    # the blocking check fails and the trips are not built on it.
    landing, good, _ = two_days
    whole = telemetry_quality.validation_frame
    monkeypatch.setattr(
        telemetry_quality, "validation_frame", lambda *a: whole(*a).drop(columns=["speed_kmh"])
    )
    result = _materialize(landing, tmp_path / "home", [str(shard_day_key(SHARD, good))])
    [check] = [e for e in result.get_asset_check_evaluations() if e.check_name == EXPECTATIONS_CHECK]
    assert not check.passed
    planned_trips = [e for e in result.get_step_success_events() if e.step_key in ("trips", "segments")]
    assert planned_trips == [], "a blocking check failure must stop trips and segments"


def test_check_lets_a_good_partition_through(two_days: tuple[Path, date, date], tmp_path: Path) -> None:
    landing, good, _ = two_days
    home = tmp_path / "home"
    result = _materialize(landing, home, [str(shard_day_key(SHARD, good))])
    assert result.success
    [check] = [e for e in result.get_asset_check_evaluations() if e.check_name == EXPECTATIONS_CHECK]
    assert check.passed
    assert good in _trip_days(home)


def test_one_bad_day_is_quarantined_and_the_other_flows(
    two_days: tuple[Path, date, date], tmp_path: Path
) -> None:
    landing, good, bad = two_days
    home = tmp_path / "home"
    keys = [str(shard_day_key(SHARD, d)) for d in (good, bad)]
    result = _materialize(landing, home, keys)
    assert result.success
    quarantine = load_quarantine(home / "lake").to_pylist()
    assert [(q["vehicle_id"], q["date"]) for q in quarantine] == [(VEHICLE_ID, bad)]
    assert "crc_pass_rate" in quarantine[0]["reason"]
    assert _trip_days(home) == {good}


def _table_rows(home: Path, table: str, order: str) -> list[tuple]:
    with duckdb.connect(str(home / "warehouse.duckdb"), read_only=True) as con:
        return con.execute(f"SELECT * FROM {table} ORDER BY {order}").fetchall()


def test_one_run_over_many_partitions_equals_one_run_per_partition(
    sim_week: tuple[Path, Path], tmp_path: Path
) -> None:
    landing, truth = sim_week
    days = _driving_days(truth)[:3]
    crossing = [
        ts
        for ts, end in zip(
            pq.read_table(truth / "trips.parquet").column("start_ts").to_pylist(),
            pq.read_table(truth / "trips.parquet").column("end_ts").to_pylist(),
            strict=True,
        )
        if ts.astimezone(ZoneInfo("Europe/Brussels")).date()
        != end.astimezone(ZoneInfo("Europe/Brussels")).date()
    ]
    # Run per partition in date order, a trip past midnight would be cut before its second day exists;
    # the daily schedule reruns the day before for that reason. Keep the comparison to what it claims.
    assume_no_crossing = not [
        ts for ts in crossing if ts.astimezone(ZoneInfo("Europe/Brussels")).date() in days
    ]
    copy = _landing_copy(landing, tmp_path / "landing", days)
    keys = [str(shard_day_key(SHARD, d)) for d in days]

    together = tmp_path / "together"
    assert _materialize(copy, together, keys).success
    apart = tmp_path / "apart"
    for key in keys:
        assert _materialize(copy, apart, [key]).success

    assert assume_no_crossing, "pick days without a trip past midnight for this comparison"
    for table, order in (("trips", "trip_id"), ("segments", "trip_id, segment_minutes, segment_index")):
        one, many = _table_rows(together, table, order), _table_rows(apart, table, order)
        assert len(one) == len(many) > 0
        for a, b in zip(one, many, strict=True):
            # DuckDB's parallel sums may add in another order: equal to the last few bits.
            assert _close(a, b), (a, b)
    for day in days:
        part = LakeLayout(Path("lake")).partition(VEHICLE_ID, date.fromisoformat(str(day)))
        assert pq.read_table(together / part).equals(pq.read_table(apart / part))


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _close(a: tuple, b: tuple) -> bool:
    return all(
        (x == pytest.approx(y, rel=1e-12, abs=1e-12)) if _number(x) and _number(y) else x == y
        for x, y in zip(a, b, strict=True)
    )
