"""Trips and segments computed by worker processes into parts, loaded by the one writer (issue 17).

The tables must be those of one process building on its own connection, to the bit; a pass's parts
belong to its run, so a failed run's parts are never loaded and a rerun never duplicates.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import duckdb
import pytest

from pipelines.integrity import compare_homes
from pipelines.layout import HomeLayout
from pipelines.warehouse import Warehouse, build_segments_range, build_trips_range, parts
from pipelines.warehouse.stage import build_segments_stage, build_trips_stage

TZ = "Europe/Brussels"
BATCH = 2  # days per pass: the week is four passes, so two workers share them


@pytest.fixture(scope="module")
def reference(week_lake: tuple[Path, dict], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The week built by one process on the build database's own connection."""
    home = tmp_path_factory.mktemp("one_connection")
    _on_the_build_database(home, *week_lake)
    return home


def _stages(home: Path, lake: Path, days: dict, run_id: str | None, workers: int) -> None:
    wh, zones = Warehouse(home), dict.fromkeys(days, TZ)
    build_trips_stage(wh, lake, days, zones, run_id=run_id, workers=workers, batch_days=BATCH)
    build_segments_stage(wh, lake, days, zones, run_id=run_id, workers=workers, batch_days=BATCH)


def _on_the_build_database(home: Path, lake: Path, days: dict) -> None:
    wh = Warehouse(home)
    with wh.connect() as con:
        for vehicle_id, vehicle_days in days.items():
            build_trips_range(con, lake, vehicle_id, vehicle_days, TZ, batch_days=BATCH)
            build_segments_range(con, lake, vehicle_id, vehicle_days, batch_days=BATCH)
    wh.publish()


def _same(a: Path, b: Path) -> None:
    result = compare_homes(a, b, ("trips", "segments"))
    assert result["trips"][0] > 10 and result["segments"][0] > 100
    assert {t: (n_a == n_b, d) for t, (n_a, n_b, d) in result.items()} == {
        "trips": (True, 0),
        "segments": (True, 0),
    }


def test_workers_build_the_tables_of_one_process_to_the_bit(
    week_lake: tuple[Path, dict], reference: Path, tmp_path: Path
) -> None:
    lake, days = week_lake
    _stages(tmp_path / "in_process", lake, days, "run-a", workers=1)
    _stages(tmp_path / "two_workers", lake, days, "run-b", workers=2)
    _same(reference, tmp_path / "in_process")
    _same(reference, tmp_path / "two_workers")
    # The segments step removed its run's parts once loaded.
    for home in ("in_process", "two_workers"):
        assert not any(HomeLayout(tmp_path / home).warehouse_parts.rglob("*.parquet"))


def test_segments_without_their_parts_compute_them(
    week_lake: tuple[Path, dict], reference: Path, tmp_path: Path
) -> None:
    lake, days = week_lake
    wh, zones = Warehouse(tmp_path / "alone"), dict.fromkeys(days, TZ)
    build_trips_stage(wh, lake, days, zones, run_id="trips-run", workers=1, batch_days=BATCH)
    with wh.connect() as con:
        con.execute("DELETE FROM segments")
    # Another run (the segments step materialized alone): the trips run's parts are not its own.
    build_segments_stage(wh, lake, days, zones, run_id="segments-run", workers=2, batch_days=BATCH)
    _same(reference, tmp_path / "alone")


def _spoil(path: Path) -> None:
    """Rewrite a part with other values: loaded, it would show in the tables."""
    con = duckdb.connect()
    con.execute(
        "COPY (SELECT * REPLACE (energy_kwh + 1 AS energy_kwh) FROM read_parquet($p)) TO $q (FORMAT parquet)",
        {"p": str(path), "q": str(path) + ".x"},
    )
    con.close()
    os.replace(str(path) + ".x", path)


def test_a_failed_compute_leaves_no_part_that_is_ever_loaded(
    week_lake: tuple[Path, dict], reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake, days = week_lake
    home = tmp_path / "failed"
    layout = HomeLayout(home)
    real = parts.compute_pass
    calls = []

    def third_fails(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 3:
            raise RuntimeError("worker lost")
        return real(*args, **kwargs)

    monkeypatch.setattr(parts, "compute_pass", third_fails)
    wh, zones = Warehouse(home), dict.fromkeys(days, TZ)
    with pytest.raises(RuntimeError, match="worker lost"):
        build_trips_stage(wh, lake, days, zones, run_id="r1", workers=1, batch_days=BATCH)
    monkeypatch.setattr(parts, "compute_pass", real)
    left = sorted(layout.warehouse_parts.rglob("*.parquet"))
    assert len(left) == 4  # trips and segments of the two passes computed before the failure
    for path in left:
        _spoil(path)
    # The step retried in the same run replaces its parts; a later run never sees them.
    build_trips_stage(wh, lake, days, zones, run_id="r1", workers=1, batch_days=BATCH)
    build_segments_stage(wh, lake, days, zones, run_id="r1", workers=1, batch_days=BATCH)
    _same(reference, home)
    with pytest.raises(RuntimeError, match="worker lost"):
        monkeypatch.setattr(parts, "compute_pass", third_fails)
        calls.clear()
        build_trips_stage(wh, lake, days, zones, run_id="r2", workers=1, batch_days=BATCH)
    monkeypatch.setattr(parts, "compute_pass", real)
    for path in layout.warehouse_parts.rglob("*.parquet"):
        _spoil(path)
    _stages(home, lake, days, "r3", workers=2)
    _same(reference, home)
    # r2's folder is kept until it is stale (the trips step of a later run removes it then).
    r2 = layout.warehouse_parts / "run-r2"
    keep = parts.run_parts(layout, "r4")
    assert parts.remove_stale_parts(layout, keep) == [] and r2.is_dir()
    old = time.time() - parts.STALE_AFTER_S - 60
    for path in [r2, *r2.rglob("*")]:
        os.utime(path, (old, old))
    assert parts.remove_stale_parts(layout, keep) == [r2] and not r2.exists()


def test_a_pass_beyond_its_memory_limit_spills_and_gives_the_same_tables(
    week_lake: tuple[Path, dict], reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker's DuckDB spills to its own folder under ``HOME/.build/duckdb_tmp``, which nothing has
    created yet on a fresh HOME; the spilled pass gives the same rows, and its folder is removed."""
    lake, days = week_lake
    home = tmp_path / "spilled"
    monkeypatch.setenv("EV_ENERGY_DUCKDB_MEMORY", "64MB")  # a two-day pass spills at 64MB
    _stages(home, lake, days, "small", workers=1)
    _same(reference, home)
    assert not any(HomeLayout(home).duckdb_temp_dir.glob("worker-*"))
