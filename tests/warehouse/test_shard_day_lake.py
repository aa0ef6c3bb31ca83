"""The shard-day lake: one object per shard-day holds every vehicle of it, a run replaces only its
vehicles' rows, two runs of one shard-day both survive, and an old one-file-per-vehicle-day lake
migrates to the same tables."""

from __future__ import annotations

import json
import threading
from datetime import UTC, date, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from pipelines.ingest.lake import (
    ShardDayWriter,
    lake_vehicle_days,
    migrate_lake,
    read_reports,
    staged_table,
    vehicle_rows,
    write_partition,
)
from pipelines.ingest.stage import ingest_vehicle_days, shard_locks
from pipelines.layout import HomeLayout, LakeLayout
from pipelines.quality import quarantine
from pipelines.shards import shard_key, shard_of
from pipelines.warehouse import Warehouse

from .scenario import VEHICLE, Scenario, build_days

OTHER = "leaf08"  # shares leaf01's shard (s12 of 16)
assert shard_of(OTHER) == shard_of(VEHICLE)


def _as(table: pa.Table, vehicle_id: str, rows: int | None = None) -> pa.Table:
    """``table``'s first ``rows`` rows as vehicle ``vehicle_id``'s."""
    table = table.slice(0, rows) if rows is not None else table
    i = table.schema.get_field_index("vehicle_id")
    return table.set_column(i, table.schema.field(i), pa.array([vehicle_id] * len(table), pa.string()))


@pytest.fixture
def first_day(lake: Path) -> tuple[date, pa.Table]:
    day = lake_vehicle_days(lake)[VEHICLE][0]
    return day, vehicle_rows(LakeLayout(lake).partition(VEHICLE, day), VEHICLE)


def test_a_one_vehicle_rerun_replaces_only_its_rows(lake: Path, first_day: tuple[date, pa.Table]) -> None:
    day, rows = first_day
    path = write_partition(lake, OTHER, day, _as(rows, OTHER, 20), {"run": "b"})
    assert path == LakeLayout(lake).partition(VEHICLE, day)  # one object for the shard-day
    write_partition(lake, VEHICLE, day, rows.slice(0, 3), {"run": "a2"})  # the rerun of one vehicle
    assert vehicle_rows(path, OTHER).equals(_as(rows, OTHER, 20))
    assert vehicle_rows(path, VEHICLE).equals(rows.slice(0, 3))
    meta = pq.read_metadata(path)
    assert meta.num_row_groups == 2 and meta.num_rows == 23
    ids = pq.read_table(path, columns=["vehicle_id"])["vehicle_id"].to_pylist()
    assert ids == sorted(ids)  # sorted by vehicle: a row group each
    write_partition(lake, VEHICLE, day, rows.slice(0, 0), {"run": "a3"})  # no rows now: it leaves
    assert pq.read_metadata(path).num_rows == 20
    assert read_reports(lake, day, shard_key(shard_of(VEHICLE)))[VEHICLE] == {"run": "a3"}
    write_partition(lake, OTHER, day, rows.slice(0, 0), {})
    assert not path.exists()  # no rows left, no object


def test_two_runs_of_one_shard_day_keep_both_vehicles(home: Path, first_day: tuple[date, pa.Table]) -> None:
    """Two writers of the same shard-day at once, each its own vehicle, 8 times over: every write
    reads, replaces and writes under the shard's lock, so neither loses the other's rows."""
    day, rows = first_day
    layout = HomeLayout(home)
    errors: list[BaseException] = []

    def run(vehicle_id: str, n: int) -> None:
        try:
            for k in range(1, 9):
                writer = ShardDayWriter(
                    layout.lake.root, home / f"staging-{vehicle_id}-{k}", shard_locks(layout)
                )
                writer.add(vehicle_id, day, _as(rows, vehicle_id, n + k), {"k": k})
                writer.flush()
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(v, n)) for v, n in ((VEHICLE, 100), (OTHER, 200))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    path = layout.lake.partition(VEHICLE, day)
    assert len(vehicle_rows(path, VEHICLE)) == 108 and len(vehicle_rows(path, OTHER)) == 208
    reports = read_reports(layout.lake.root, day, shard_key(shard_of(VEHICLE)))
    assert reports[VEHICLE] == reports[OTHER] == {"k": 8}


def _old_layout(lake: Path, old: Path) -> int:
    """The lake ``lake`` rewritten in the old layout under ``old`` (one file per vehicle-day)."""
    n = 0
    for vehicle_id, days in lake_vehicle_days(lake).items():
        for day in days:
            folder = f"vehicle={vehicle_id}/date={day.isoformat()}"
            part = old / "telemetry_1hz" / folder / "part-0.parquet"
            part.parent.mkdir(parents=True)
            table = vehicle_rows(LakeLayout(lake).partition(vehicle_id, day), vehicle_id)
            pq.write_table(table, part, compression="zstd")
            report = old / "ingest_reports" / folder / "report.json"
            report.parent.mkdir(parents=True)
            reports = read_reports(lake, day, shard_key(shard_of(vehicle_id)))
            report.write_text(json.dumps(reports[vehicle_id]))
            n += 1
    return n


def test_an_old_layout_lake_is_refused_then_migrates_to_the_same_tables(
    home: Path, lake: Path, scenario: Scenario, tmp_path: Path
) -> None:
    days = lake_vehicle_days(lake)[VEHICLE]
    for day in days:  # a second vehicle of the shard, so the objects hold two
        rows = vehicle_rows(LakeLayout(lake).partition(VEHICLE, day), VEHICLE)
        write_partition(lake, OTHER, day, _as(rows, OTHER), {"copy_of": VEHICLE})
    old_home = tmp_path / "old"
    assert _old_layout(lake, old_home / "lake") == 2 * len(days)

    log = type("L", (), {"error": print, "warning": print, "info": print})()
    with pytest.raises(
        ValueError, match=r"vehicle=leaf0\d is the old lake layout.*ev-energy migrate-lake HOME"
    ):
        ingest_vehicle_days(tmp_path / "landing", old_home, {}, run_id=None, log=log)

    done = migrate_lake(old_home / "lake")
    assert (done.files, done.reports, len(done.objects)) == (2 * len(days), 2 * len(days), len(days))
    assert not list((old_home / "lake").rglob("vehicle=*"))  # nothing of the old layout is left
    assert migrate_lake(old_home / "lake").files == 0  # idempotent
    for day in days:
        for vehicle_id in (VEHICLE, OTHER):
            new = LakeLayout(old_home / "lake").partition(vehicle_id, day)
            assert vehicle_rows(new, vehicle_id).equals(
                vehicle_rows(LakeLayout(lake).partition(vehicle_id, day), vehicle_id)
            )
        shard = shard_key(shard_of(VEHICLE))
        assert read_reports(old_home / "lake", day, shard) == read_reports(lake, day, shard)

    # The trips built from the migrated lake are the trips built from the lake written directly.
    tables = []
    for h in (home, old_home):
        wh = Warehouse(h)
        build_days(wh, h / "lake", days)
        with wh.connect() as con:
            trips = con.sql("SELECT * FROM trips ORDER BY trip_id").to_arrow_table()
            assert trips.num_rows == len(scenario.expected)
            tables.append(trips)
    assert tables[0].equals(tables[1])
    assert pc.sum(tables[0]["energy_kwh"]).as_py() > 0


THIRD = next(f"leaf{i:02d}" for i in range(2, 99) if shard_of(f"leaf{i:02d}") != shard_of(VEHICLE))


def test_the_quarantine_is_one_object_per_shard_and_two_runs_of_a_shard_keep_both_verdicts(
    home: Path,
) -> None:
    layout = HomeLayout(home)
    lake = layout.lake.root
    day = date(2013, 1, 7)
    quarantine.update(
        lake,
        validated=[],
        entries=[
            quarantine.QuarantineEntry(VEHICLE, day, "crc"),
            quarantine.QuarantineEntry(THIRD, day, "gap"),
        ],
    )
    objects = quarantine.quarantine_objects(lake)
    assert [p.name for p in objects] == sorted(
        f"shard={shard_key(shard_of(v))}.parquet" for v in (VEHICLE, THIRD)
    )
    third_object = layout.lake.quarantine(shard_key(shard_of(THIRD)))
    third_bytes = third_object.read_bytes()

    # Two runs of one shard (two threads, as two runs on one host are two processes) each rewrite the
    # shard's object 8 times, quarantining and clearing their own vehicle: both verdicts survive.
    errors: list[BaseException] = []

    def run(vehicle_id: str) -> None:
        try:
            for k in range(8):
                entry = quarantine.QuarantineEntry(vehicle_id, day, f"run {k}")
                quarantine.update(
                    lake, validated=[(vehicle_id, day)], entries=[entry], lock=shard_locks(layout)
                )
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    threads = [threading.Thread(target=run, args=(v,)) for v in (VEHICLE, OTHER)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    rows = {(r["vehicle_id"], r["reason"]) for r in quarantine.load(lake).to_pylist()}
    assert rows == {(VEHICLE, "run 7"), (OTHER, "run 7"), (THIRD, "gap")}
    assert third_object.read_bytes() == third_bytes  # the other shard's object was never rewritten

    # A day that passes leaves; a shard with nothing left keeps no object.
    quarantine.update(lake, validated=[(THIRD, day)], entries=[])
    assert not third_object.exists()
    assert {r["vehicle_id"] for r in quarantine.load(lake).to_pylist()} == {VEHICLE, OTHER}


def test_an_old_lake_wide_quarantine_is_refused_then_split_into_its_shards(lake: Path) -> None:
    days = [date(2013, 1, 6), date(2013, 1, 7)]
    rows = [
        {
            "vehicle_id": v,
            "date": d,
            "reason": f"{v} {d}",
            "report": "{}",
            "run_id": "old",
            "recorded_at": datetime(2014, 1, 1, tzinfo=UTC),
        }
        for v in (VEHICLE, THIRD)
        for d in days
    ]
    legacy = LakeLayout(lake).legacy_quarantine()
    legacy.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(rows, schema=quarantine.SCHEMA), legacy)
    wh = Warehouse(lake.parent)
    with wh.connect() as con, pytest.raises(ValueError, match=r"old lake-wide quarantine.*migrate-lake"):
        wh.refresh_telemetry_view(con, lake)

    assert migrate_lake(lake).quarantine_rows == 4
    assert not legacy.exists()
    assert migrate_lake(lake).quarantine_rows == 0  # idempotent
    moved = sorted((r["vehicle_id"], r["date"], r["reason"]) for r in quarantine.load(lake).to_pylist())
    assert moved == sorted((r["vehicle_id"], r["date"], r["reason"]) for r in rows)
    assert len(quarantine.quarantine_objects(lake)) == 2
    with wh.connect() as con:  # the view now leaves the moved days out
        wh.refresh_telemetry_view(con, lake)
        left = {
            d
            for (d,) in con.execute(
                "SELECT DISTINCT date FROM telemetry WHERE vehicle_id = ?", [VEHICLE]
            ).fetchall()
        }
    assert left.isdisjoint(days)


def test_a_writer_leaves_its_staging_readable_beside_the_object(
    home: Path, first_day: tuple[date, pa.Table]
) -> None:
    """The staged vehicle-day stays readable beside the object written from it: the stage's
    validation reads it while the writer writes (the stage removes its staging folder at its end)."""
    day, rows = first_day
    layout = HomeLayout(home)
    staging = home / "staging"
    writer = ShardDayWriter(layout.lake.root, staging, shard_locks(layout))
    writer.add(VEHICLE, day, _as(rows, VEHICLE, 30), {"k": 1})
    [path] = writer.flush()
    assert len(vehicle_rows(path, VEHICLE)) == 30
    assert staged_table(staging, VEHICLE, day).num_rows == 30
