"""The command line answers bad input with a message naming what was wrong (exit status 2); `sql` reads only."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from pipelines.cli import main


def test_run_names_a_missing_landing_zone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--landing", str(tmp_path / "nowhere"), "--home", str(tmp_path / "home")]) == 2
    err = capsys.readouterr().err
    assert "landing zone" in err and "does not exist" in err


def test_run_refuses_a_file_as_home(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "landing" / "leaf01").mkdir(parents=True)
    (tmp_path / "home").write_text("not a folder")
    assert main(["run", "--landing", str(tmp_path / "landing"), "--home", str(tmp_path / "home")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_run_names_a_vehicle_that_is_not_there(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "landing" / "leaf01").mkdir(parents=True)
    args = [
        "run",
        "--landing",
        str(tmp_path / "landing"),
        "--home",
        str(tmp_path / "home"),
        "--vehicle",
        "leaf09",
    ]
    assert main(args) == 2
    assert "leaf09" in capsys.readouterr().err


def test_simulate_refuses_truth_inside_the_landing_zone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["simulate", "--out", str(tmp_path), "--truth", str(tmp_path / "truth"), "--end", "2013-01-01"]
    assert main([*args, "--no-progress"]) == 2
    assert "must not be inside" in capsys.readouterr().err


def test_simulate_refuses_an_end_before_the_start(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "--out", str(tmp_path / "l"), "--truth", str(tmp_path / "t"), "--start", "2014-01-02"]
    assert main([*args, "--end", "2014-01-01", "--no-progress"]) == 2
    assert "before --start" in capsys.readouterr().err


@pytest.fixture
def warehouse_home(tmp_path: Path) -> Path:
    """A HOME with a tiny published warehouse: two trips."""
    import duckdb

    home = tmp_path / "home"
    home.mkdir()
    with duckdb.connect(str(home / "warehouse.duckdb")) as con:
        con.execute("CREATE TABLE trips (trip_id VARCHAR, distance_km DOUBLE, energy_kwh DOUBLE)")
        con.execute("INSERT INTO trips VALUES ('a', 12.345678912, 2.5), ('b', 3.0, NULL)")
    return home


def test_sql_prints_a_table(warehouse_home: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sql", "--home", str(warehouse_home), "SELECT * FROM trips ORDER BY trip_id"]) == 0
    out = capsys.readouterr().out
    assert "trip_id" in out and "12.3457" in out and "NULL" in out and "2 row(s)" in out


def test_sql_csv_prints_every_value(warehouse_home: Path, capsys: pytest.CaptureFixture[str]) -> None:
    query = "SELECT trip_id, distance_km, energy_kwh FROM trips ORDER BY trip_id"
    assert main(["sql", "--home", str(warehouse_home), "--csv", query]) == 0
    assert capsys.readouterr().out == "trip_id,distance_km,energy_kwh\na,12.345678912,2.5\nb,3.0,\n"


def test_sql_home_from_the_environment(
    warehouse_home: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("EV_ENERGY_HOME", str(warehouse_home))
    assert main(["sql", "--csv", "SELECT count(*) AS n FROM trips"]) == 0
    assert capsys.readouterr().out == "n\n2\n"


@pytest.mark.parametrize(
    ("query", "says"),
    [
        ("SELEC 1", "syntax error"),
        ("SELECT * FROM nope", "nope"),
        ("CREATE TABLE x (a INT)", "read-only"),
        ("DELETE FROM trips", "read-only"),
    ],
)
def test_sql_names_the_problem_in_one_line(
    warehouse_home: Path, capsys: pytest.CaptureFixture[str], query: str, says: str
) -> None:
    before = (warehouse_home / "warehouse.duckdb").read_bytes()
    assert main(["sql", "--home", str(warehouse_home), query]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ev-energy sql: ") and says in err and err.count("\n") == 1, err
    assert (warehouse_home / "warehouse.duckdb").read_bytes() == before


def test_sql_names_a_missing_warehouse(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sql", "--home", str(tmp_path), "SELECT 1"]) == 2
    err = capsys.readouterr().err
    assert (
        err
        == f"ev-energy sql: no warehouse at {tmp_path / 'warehouse.duckdb'} (run `ev-energy run` first, or give --home)\n"
    )


def test_shard_of_prints_the_launchpad_run_of_one_vehicle(capsys: pytest.CaptureFixture[str]) -> None:
    """What a UI user pastes is the run `ev-energy run --vehicle` launches: same range, same config."""
    import json
    from datetime import date

    from assets.partitions import vehicle_backfill

    assert main(["shard-of", "leaf01", "--start", "2014-01-01", "--end", "2014-03-31"]) == 0
    out = capsys.readouterr().out.splitlines()
    tags, config = vehicle_backfill("leaf01", date(2014, 1, 1), date(2014, 3, 31))
    assert out[0] == "vehicle leaf01: shard s12"
    start, end = tags["dagster/asset_partition_range_start"], tags["dagster/asset_partition_range_end"]
    assert (
        out[1]
        == f"partition range (job vehicle_days): {start} ... {end}"
        == ("partition range (job vehicle_days): 2014-01-01|s12 ... 2014-03-31|s12")
    )
    assert json.loads(out[-1]) == config


def test_migrate_lake_moves_an_old_layout_into_shard_day_objects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`ev-energy migrate-lake HOME`: two vehicles of one shard-day in old per-vehicle-day files become
    one object holding both, the old lake-wide quarantine its shard's object, and the published
    warehouse's telemetry view reads the new objects; a second call finds nothing left to move."""
    import json
    from datetime import UTC, date, datetime

    import duckdb
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipelines.ingest.lake import TELEMETRY_SCHEMA, vehicle_rows
    from pipelines.layout import HomeLayout
    from pipelines.quality import quarantine
    from pipelines.warehouse import Warehouse

    with Warehouse(tmp_path).connect():  # a HOME that already has a build database, as after a run
        pass
    lake = HomeLayout(tmp_path).lake
    day = date(2014, 1, 2)
    old_quarantine = [{"vehicle_id": "leaf08", "date": date(2014, 1, 3), "reason": "crc", "report": "",
                       "run_id": "old", "recorded_at": datetime(2014, 1, 4, tzinfo=UTC)}]  # fmt: skip
    lake.legacy_quarantine().parent.mkdir(parents=True)
    pq.write_table(pa.Table.from_pylist(old_quarantine, schema=quarantine.SCHEMA), lake.legacy_quarantine())
    for vehicle_id, n in (("leaf01", 3), ("leaf08", 5)):  # one shard (s12 of 16)
        columns = {f.name: pa.nulls(n, f.type) for f in TELEMETRY_SCHEMA}
        columns["vehicle_id"] = pa.array([vehicle_id] * n)
        columns["ts"] = pa.array([datetime(2014, 1, 2, 8, 0, i, tzinfo=UTC) for i in range(n)])
        folder = f"vehicle={vehicle_id}/date={day}"
        (lake.telemetry_root / folder).mkdir(parents=True)
        pq.write_table(
            pa.table(columns, schema=TELEMETRY_SCHEMA), lake.telemetry_root / folder / "part-0.parquet"
        )
        (lake.root / "ingest_reports" / folder).mkdir(parents=True)
        (lake.root / "ingest_reports" / folder / "report.json").write_text(json.dumps({"rows": n}))
    assert main(["migrate-lake", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith(
        "moved 2 vehicle-day file(s) and 2 report(s) into 1 shard-day object(s)"
    )
    path = lake.partition("leaf01", day)
    assert [len(vehicle_rows(path, v)) for v in ("leaf01", "leaf08")] == [3, 5]
    assert not (lake.telemetry_root / "vehicle=leaf01").exists()
    assert quarantine.load(lake.root).to_pylist() == old_quarantine and not lake.legacy_quarantine().exists()
    with duckdb.connect(str(HomeLayout(tmp_path).warehouse), read_only=True) as con:
        assert con.execute("SELECT count(*) FROM telemetry").fetchone() == (8,)
        assert con.execute("SELECT vehicle_id, date FROM telemetry_quarantine").fetchall() == [
            ("leaf08", date(2014, 1, 3))
        ]
    assert main(["migrate-lake", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("moved 0 vehicle-day file(s)")


def test_the_run_command_exits_after_threads_and_exit_handlers_without_the_teardown() -> None:
    script = textwrap.dedent(
        """
        import atexit, sys, threading, time
        from pipelines.cli import exit_without_teardown
        atexit.register(lambda: print("exit handler", flush=True))
        threading.Thread(target=lambda: (time.sleep(0.2), print("thread joined"))).start()
        print("buffered", end="")
        exit_without_teardown(3)
        print("never")
        """
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert done.returncode == 3
    assert done.stdout.split() == ["bufferedthread", "joined", "exit", "handler"]
