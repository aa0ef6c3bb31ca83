"""The warehouse file: schema and comments, telemetry view, notes, and publishing under a reader."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import duckdb
import pytest

from pipelines.quality import quarantine
from pipelines.warehouse import (
    Warehouse,
    WarehouseBusyError,
    build_segments_stage,
    build_trips_stage,
    ensure_schema,
    load_sql,
)
from pipelines.warehouse.sql import sql_dir

from .reader_proc import start, stop
from .scenario import D_NEXT, D_PREV, TZ, VEHICLE, D, build_days

TABLES = ["trips", "segments", "screening", "fits", "coefficients", "predictions", "accuracy", "trip_notes"]


def test_paths(tmp_path: Path) -> None:
    wh = Warehouse(tmp_path)
    assert wh.build_path == tmp_path.resolve() / ".build" / "warehouse.duckdb"
    assert wh.published_path == tmp_path.resolve() / "warehouse.duckdb"


def test_build_connections_are_bounded_by_the_memory_setting(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    wh = Warehouse(tmp_path)
    with wh.connect() as con:  # the default: 512MB, spilling under the build folder
        limit, temp = con.execute(
            "SELECT current_setting('memory_limit'), current_setting('temp_directory')"
        ).fetchone()
    assert limit in ("488.2 MiB", "512.0 MB") and Path(temp) == tmp_path / ".build" / "duckdb_tmp"
    monkeypatch.setenv("EV_ENERGY_DUCKDB_MEMORY", "1GiB")
    with wh.connect() as con:
        assert con.execute("SELECT current_setting('memory_limit')").fetchone()[0] == "1.0 GiB"
    monkeypatch.setenv("EV_ENERGY_DUCKDB_MEMORY", "lots")
    with pytest.raises(ValueError, match=r"EV_ENERGY_DUCKDB_MEMORY.*'lots'"):
        wh.connect().__enter__()


def test_load_sql_and_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert "CREATE TABLE IF NOT EXISTS trips" in load_sql("schema/trips")
    (tmp_path / "x.sql").write_text("SELECT 1;")
    monkeypatch.setenv("EV_ENERGY_SQL_DIR", str(tmp_path))
    assert load_sql("x") == "SELECT 1;"
    with pytest.raises(FileNotFoundError):
        load_sql("trips")


def test_schema_is_idempotent_and_every_column_commented(wh: Warehouse, lake: Path) -> None:
    with wh.connect() as con:
        wh.refresh_telemetry_view(con, lake)
    with wh.connect() as con:  # second open re-runs the schema files
        wh.refresh_telemetry_view(con, lake)
        tables = dict(con.execute("SELECT table_name, comment FROM duckdb_tables()").fetchall())
        views = dict(
            con.execute("SELECT view_name, comment FROM duckdb_views() WHERE NOT internal").fetchall()
        )
        cols = con.execute(
            "SELECT table_name, column_name, comment FROM duckdb_columns()"
            " WHERE table_name IN (SELECT unnest($t::VARCHAR[]))",
            {"t": [*TABLES, "telemetry"]},
        ).fetchall()
    for t in TABLES:
        assert tables.get(t), t
    assert views.get("telemetry")
    missing = [(t, c) for t, c, comment in cols if not comment]
    assert missing == []
    assert {t for t, _, _ in cols} == {*TABLES, "telemetry"}


def test_schema_runs_again_only_when_its_files_or_a_table_changed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipelines.warehouse import store

    con = duckdb.connect(str(tmp_path / "w.duckdb"))
    ensure_schema(con)
    ran: list[str] = []
    run_sql = store.run_sql
    monkeypatch.setattr(store, "run_sql", lambda c, name, *a: ran.append(name) or run_sql(c, name, *a))
    ensure_schema(con)
    assert not [n for n in ran if n.startswith("schema/")]
    con.execute("DROP TABLE trip_notes")
    ensure_schema(con)
    assert "schema/trip_notes.sql" in ran
    assert con.execute("SELECT count(*) FROM duckdb_tables() WHERE table_name = 'trip_notes'").fetchone()[0]
    sql = tmp_path / "sql"
    shutil.copytree(sql_dir(), sql)
    with open(sql / "schema" / "trips.sql", "a") as fh:
        fh.write("COMMENT ON COLUMN trips.trip_id IS 'changed';\n")
    monkeypatch.setenv("EV_ENERGY_SQL_DIR", str(sql))
    ran.clear()
    ensure_schema(con)
    assert "schema/trips.sql" in ran
    comment = "SELECT comment FROM duckdb_columns() WHERE table_name = 'trips' AND column_name = 'trip_id'"
    assert con.execute(comment).fetchone()[0] == "changed"


def test_contract_columns(wh: Warehouse) -> None:
    with wh.connect() as con:
        trips = [r[0] for r in con.execute("DESCRIBE trips").fetchall()]
        segs = [r[0] for r in con.execute("DESCRIBE segments").fetchall()]
        coef = {r[0] for r in con.execute("DESCRIBE coefficients").fetchall()}
    assert trips[:5] == ["trip_id", "vehicle_id", "date", "start_ts", "end_ts"] and len(trips) == 55
    # the extended model's inputs (sql/trips.sql, sql/trip_places.sql), added to older warehouses too
    assert {"net_elevation_m", "elevation_source", "hilliness_m", "park_h", "regen_cap_share"} <= set(trips)
    assert "driving_h" in trips and trips.index("driving_h") == trips.index("duration_h") + 1
    assert segs == [
        "trip_id", "vehicle_id", "date", "segment_minutes", "segment_index", "start_ts", "end_ts", "partial",
        "n_samples", "duration_h", "distance_km", "aero", "aux", "kinetic", "kinetic_pos", "kinetic_neg",
        "climb_m", "descent_m", "cmf", "cmf_pos", "cmf_neg", "mean_ambient_c", "hvac_share", "energy_kwh",
        "traction_kwh", "regen_kwh",
    ]  # fmt: skip
    assert {"model", "year", "vehicle_id", "term", "b", "se", "beta", "p_value", "contribution_pct",
            "adj_r2", "n"} <= coef  # fmt: skip


def test_telemetry_view_empty_lake_then_files_then_quarantine(tmp_path: Path, lake: Path) -> None:
    wh = Warehouse(tmp_path / "h")
    with wh.connect() as con:
        wh.refresh_telemetry_view(con, tmp_path / "no-lake-yet")
        assert con.execute("SELECT count(*) FROM telemetry").fetchone()[0] == 0
        wh.refresh_telemetry_view(con, lake)
        per_day = dict(con.execute("SELECT date, count(*) FROM telemetry GROUP BY ALL").fetchall())
        assert set(per_day) == {D_PREV, D, D_NEXT}
        quarantine.update(lake, validated=[], entries=[quarantine.QuarantineEntry(VEHICLE, D, "bad")])
        wh.refresh_telemetry_view(con, lake)
        assert set(dict(con.execute("SELECT date, count(*) FROM telemetry GROUP BY ALL").fetchall())) == {
            D_PREV,
            D_NEXT,
        }
    # The published view reads by absolute path: open it from another working directory.
    published = wh.publish()
    other = tmp_path / "elsewhere"
    other.mkdir()
    out = subprocess.run(
        [sys.executable, "-c", "import duckdb,sys; c=duckdb.connect(sys.argv[1], read_only=True);"
         " print(c.execute('SELECT count(*) FROM telemetry').fetchone()[0])", str(published)],
        cwd=other, capture_output=True, text=True, check=True, timeout=60,
    )  # fmt: skip
    assert int(out.stdout) == per_day[D_PREV] + per_day[D_NEXT]


def test_notes_survive_rebuilds_and_publish(wh: Warehouse, lake: Path) -> None:
    build_days(wh, lake, [D])
    with wh.connect() as con:
        trip_id = con.execute("SELECT min(trip_id) FROM trips").fetchone()[0]
    wh.add_trip_note(trip_id, "GPS looked wrong near the tunnel", author="ana", decision="exclude")
    build_days(wh, lake, [D])
    con = duckdb.connect(str(wh.publish()), read_only=True)
    try:
        assert con.execute("SELECT n.decision FROM trip_notes n JOIN trips t USING (trip_id)").fetchall() == [
            ("exclude",)
        ]
    finally:
        con.close()


def test_publish_refuses_while_build_db_is_open(wh: Warehouse) -> None:
    with wh.connect(), pytest.raises(WarehouseBusyError):
        wh.publish(wait_s=0.2)
    assert wh.publish().is_file()  # fine once closed


def test_held_keeps_the_lock_between_connections(wh: Warehouse) -> None:
    """A stage that reads, closes its connection and writes later (the model stage) holds the build
    lock over both: publish() cannot come in between, and its own connections do not wait on it."""
    with wh.held():
        with wh.connect() as con:
            con.execute("SELECT 1")
        with pytest.raises(WarehouseBusyError):
            wh.publish(wait_s=0.2)
        with wh.connect() as con:
            con.execute("SELECT 1")
    assert wh.publish().is_file()


def _state(path: Path) -> list:
    con = duckdb.connect(str(path), read_only=True)
    try:
        from .reader_proc import STATE

        return list(con.execute(STATE).fetchone())
    finally:
        con.close()


def test_readers_through_build_and_publish(wh: Warehouse, lake: Path) -> None:
    build_days(wh, lake, [D])
    old = _state(wh.publish())
    readers = {mode: start(wh.published_path, mode) for mode in ("held", "fresh")}
    try:
        time.sleep(0.2)
        # The writer does not fail: it opens, rewrites and publishes while one reader holds
        # the published file open and another keeps opening it. As in a run, the trips stage
        # publishes (trips new, segments not yet), then the segments stage publishes again.
        by_vehicle = {VEHICLE: [D_PREV, D, D_NEXT]}
        build_trips_stage(wh, lake, by_vehicle, {VEHICLE: TZ})
        mid = _state(wh.published_path)
        build_segments_stage(wh, lake, by_vehicle, {VEHICLE: TZ})
        new = _state(wh.published_path)
        time.sleep(0.3)
    finally:
        results = {mode: stop(proc) for mode, proc in readers.items()}
    assert results["held"]["errors"] == [] and results["fresh"]["errors"] == []
    assert new != old and new[1] > old[1] and mid[1] == new[1] and mid[2] == old[2]
    # The long-lived connection keeps the state it opened; fresh connections see only published
    # versions (old, after trips, after segments), in that order, never a half-written one.
    held, fresh = results["held"]["states"], results["fresh"]["states"]
    assert held and all(s == old for s in held)
    versions = [old, mid, new]
    assert fresh and all(s in versions for s in fresh)
    assert fresh[0] == old and fresh[-1] == new
    seen = [versions.index(s) for s in fresh]
    assert seen == sorted(seen)
    assert not list(wh.home.glob(".warehouse.duckdb.tmp-*"))
    assert os.path.exists(wh.build_path) and not os.path.exists(str(wh.build_path) + ".wal")
