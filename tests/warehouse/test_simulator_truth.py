"""Accuracy against the simulator's truth: simulate a fortnight, ingest it, detect trips, compare.

What must hold (the issue): at least 99 % of true trips found one-to-one; for clean trips, energy and
distance within 1 % of the truth. Runs the real path: pipelines.simulate -> pipelines.ingest ->
Parquet lake -> build_trips_and_segments_range.
"""

from __future__ import annotations

from datetime import date
from pathlib import Path

import duckdb
import pytest

from pipelines import vehicles
from pipelines.ingest.lake import lake_vehicle_days
from pipelines.warehouse import Warehouse, build_segments_stage, build_trips_stage

simulate_mod = pytest.importorskip("pipelines.simulate")
ingest = pytest.importorskip("pipelines.ingest")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    base = tmp_path_factory.mktemp("sim")
    land, truth, lake = base / "landing", base / "truth", base / "lake"
    simulate_mod.simulate(
        land, truth, vehicles=1, start=date(2013, 3, 1), end=date(2013, 3, 14), seed=1, progress=False
    )
    for vdir in sorted(p for p in land.iterdir() if p.is_dir()):
        cfg = ingest.read_vehicle_config(vdir)
        for d in ingest.discover_days(vdir, cfg):
            r = ingest.build_telemetry_day(vdir, cfg, d)
            ingest.write_partition(lake, vdir.name, d, r.table, r.report)
    return base, truth, lake


def test_trips_match_truth(simulated: tuple[Path, Path, Path]) -> None:
    base, truth, lake = simulated
    wh = Warehouse(base / "home")
    days = lake_vehicle_days(lake)
    timezones = vehicles.timezones(base / "landing", days)
    build_trips_stage(wh, lake, days, timezones)
    assert build_segments_stage(wh, lake, days, timezones).offending == []
    with wh.connect() as con:
        con.execute(
            "CREATE TEMP TABLE truth AS SELECT * FROM read_parquet($p)", {"p": str(truth / "trips.parquet")}
        )
        # Overlap pairs between true and detected trips: one-to-one means each side has exactly one.
        con.execute(
            """
            CREATE TEMP TABLE pairs AS
            SELECT t.trip_id AS true_id, w.trip_id AS found_id, t.label,
                   t.distance_km AS true_km, w.distance_km AS km, t.energy_kwh AS true_kwh, w.energy_kwh AS kwh
            FROM truth AS t JOIN trips AS w
              ON w.vehicle_id = t.vehicle_id AND w.start_ts <= t.end_ts AND w.end_ts >= t.start_ts
            """
        )
        n_true = con.execute("SELECT count(*) FROM truth").fetchone()[0]
        one_to_one = con.execute(
            """
            SELECT count(*) FROM pairs
            WHERE true_id IN (SELECT true_id FROM pairs GROUP BY 1 HAVING count(*) = 1)
              AND found_id IN (SELECT found_id FROM pairs GROUP BY 1 HAVING count(*) = 1)
            """
        ).fetchone()[0]
        clean = con.execute("SELECT true_km, km, true_kwh, kwh FROM pairs WHERE label = 'clean'").fetchall()
        n_found = con.execute("SELECT count(*) FROM trips").fetchone()[0]
    assert n_true >= 20
    assert one_to_one >= 0.99 * n_true
    assert n_found == n_true  # nothing extra (charging, pre-conditioning) taken for a trip
    assert clean, "the fortnight should hold clean trips"
    for true_km, km, true_kwh, kwh in clean:
        assert km == pytest.approx(true_km, rel=0.01)
        assert kwh == pytest.approx(true_kwh, rel=0.01)


def test_published_copy_holds_the_fortnight(simulated: tuple[Path, Path, Path]) -> None:
    base, _, lake = simulated
    wh = Warehouse(base / "home")
    with wh.connect() as con:
        wh.refresh_telemetry_view(con, lake)
    con = duckdb.connect(str(wh.publish()), read_only=True)
    try:
        trips, tele = con.execute(
            "SELECT (SELECT count(*) FROM trips), (SELECT count(*) FROM telemetry)"
        ).fetchone()
    finally:
        con.close()
    assert trips > 0 and tele > trips
