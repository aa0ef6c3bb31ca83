"""Benchmark: telemetry_1hz Parquet -> trips and all segments, one vehicle over two years.

    .venv/bin/python bench/bench_trips.py [--home /tmp/ev-energy-bench] [--daily]

Setup (timed separately, cached in --home): simulate one Leaf over 2013-2014 at 1 Hz
(``pipelines.simulate.simulate``) and ingest every day into the lake (``build_telemetry_day`` +
``write_partition``). The measured part is Parquet to tables only:

1. the two-year vehicle as the assets build it: one SQL pass per table over its 730 days
   (``build_trips_range`` then ``build_segments_range``, what ``pipelines.warehouse.stage`` runs);
2. optionally (``--daily``) the same day by day (``build_trips`` + ``build_segments`` per day), the
   cost of the daily schedule's path when used for a backfill.

A fleet (separately simulated cars, routes, drivers and upload days, through ``ev-energy run``) is
``bench/bench_fleet.py``; it replaces the clone of this vehicle's lake under 20 ids that was here.

Prints one line per measurement and a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from datetime import date
from pathlib import Path

import duckdb

from pipelines.ingest.lake import lake_vehicle_days
from pipelines.warehouse import (
    Warehouse,
    build_segments,
    build_segments_range,
    build_trips,
    build_trips_range,
    segments_sum_to_trips,
)

TZ = "Europe/Brussels"


def _lake_days(lake: Path, vehicle_id: str) -> list[date]:
    return lake_vehicle_days(lake).get(vehicle_id, [])


def _vehicles(lake: Path) -> list[str]:
    return list(lake_vehicle_days(lake))


def setup_sim_lake(base: Path, vehicles: int, start: date, end: date, seed: int) -> Path:
    """Simulate and ingest into base/lake unless already there; returns the lake root."""
    from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config, write_partition
    from pipelines.simulate import simulate

    lake = base / "lake"
    done = base / "lake.done"
    if done.exists():
        return lake
    t0 = time.perf_counter()
    if not (base / "truth" / "trips.parquet").exists():
        simulate(
            base / "landing",
            base / "truth",
            vehicles=vehicles,
            start=start,
            end=end,
            seed=seed,
            progress=False,
        )
    t_sim = time.perf_counter() - t0
    t0 = time.perf_counter()
    for vdir in sorted(p for p in (base / "landing").iterdir() if p.is_dir()):
        cfg = read_vehicle_config(vdir)
        # The file index cache: without it every day re-reads every file's time span.
        index = base / "file_index" / f"{vdir.name}.json"
        index.parent.mkdir(parents=True, exist_ok=True)
        for d in discover_days(vdir, cfg, index_path=index):
            r = build_telemetry_day(vdir, cfg, d, index_path=index)
            write_partition(lake, vdir.name, d, r.table, r.report)
    print(f"setup: simulate {t_sim:.1f} s, ingest {time.perf_counter() - t0:.1f} s ({base})", flush=True)
    done.write_text("ok\n")
    return lake


def bench_range(home: Path, lake: Path, vehicles: list[str]) -> dict:
    """One range pass per vehicle into a fresh build db; returns counts and seconds."""
    shutil.rmtree(home / ".build", ignore_errors=True)
    wh = Warehouse(home)
    per_vehicle = []
    t_all = time.perf_counter()
    with wh.connect() as con:
        for v in vehicles:
            days = _lake_days(lake, v)
            t0 = time.perf_counter()
            build_trips_range(con, lake, v, days, TZ)
            build_segments_range(con, lake, v, days)
            per_vehicle.append(time.perf_counter() - t0)
        t_build = time.perf_counter() - t_all
        bad = len(segments_sum_to_trips(con))
        trips, segments = con.execute(
            "SELECT (SELECT count(*) FROM trips), (SELECT count(*) FROM segments)"
        ).fetchone()
    t0 = time.perf_counter()
    wh.publish()
    t_publish = time.perf_counter() - t0
    probe = duckdb.connect()
    rows = probe.execute(
        "SELECT count(*) FROM read_parquet($g)", {"g": str(lake / "telemetry_1hz" / "*" / "*" / "*.parquet")}
    ).fetchone()[0]
    probe.close()
    return {
        "vehicles": len(vehicles),
        "telemetry_rows": rows,
        "trips": trips,
        "segments": segments,
        "build_s": round(t_build, 2),
        "per_vehicle_s_mean": round(sum(per_vehicle) / len(per_vehicle), 2),
        "publish_s": round(t_publish, 2),
        "db_mb": round(wh.published_path.stat().st_size / 1e6, 1),
        "sum_check_offending_rows": bad,
    }


def pair_with_truth(con: duckdb.DuckDBPyConnection, truth: Path) -> None:
    """Temp tables ``truth`` (the simulator's trips) and ``pairs`` (true and detected trips that overlap,
    with the relative distance and energy errors) on a connection to a warehouse."""
    con.execute(
        "CREATE TEMP TABLE truth AS SELECT * FROM read_parquet($p)", {"p": str(truth / "trips.parquet")}
    )
    con.execute(
        "CREATE TEMP TABLE pairs AS SELECT t.trip_id AS true_id, w.trip_id AS found_id, t.label,"
        " w.distance_km / t.distance_km - 1 AS km_err, w.energy_kwh / t.energy_kwh - 1 AS kwh_err"
        " FROM truth AS t JOIN trips AS w"
        " ON w.vehicle_id = t.vehicle_id AND w.start_ts <= t.end_ts AND w.end_ts >= t.start_ts"
    )


def repeatability(home: Path, lake: Path, vehicle_id: str) -> dict:
    """Build the vehicle's trips and segments twice on one DuckDB thread (as the pipeline does) and twice
    on all threads, into fresh homes; rows that differ between the two builds of each (compared bit for
    bit, ``pipelines.integrity.compare_homes``), and the seconds of each build side by side: what
    repeatability costs."""
    import contextlib

    from pipelines.integrity import compare_homes
    from pipelines.warehouse import build as build_module

    out: dict = {}
    for mode in ("one_thread", "all_threads"):
        homes = [home.parent / f"{home.name}_repeat_{mode}{i}" for i in (1, 2)]
        seconds = []
        pinned = build_module.single_threaded
        if mode == "all_threads":  # the build as it was before single_threaded: DuckDB's default threads
            build_module.single_threaded = lambda con: contextlib.nullcontext(con)
        try:
            for h in homes:
                shutil.rmtree(h, ignore_errors=True)
                seconds.append(bench_range(h, lake, [vehicle_id])["build_s"])
        finally:
            build_module.single_threaded = pinned
        diff = compare_homes(homes[0], homes[1], ("trips", "segments"))
        out[mode] = {
            "build_s": seconds,
            **{f"{t}_rows": a for t, (a, _, _) in diff.items()},
            **{f"{t}_differ": d for t, (_, _, d) in diff.items()},
        }
    out["one_thread_over_all_threads"] = round(
        min(out["one_thread"]["build_s"]) / min(out["all_threads"]["build_s"]), 2
    )
    return out


def accuracy(home: Path, truth: Path) -> dict:
    """Detected trips of the published warehouse against the simulator's truth."""
    con = duckdb.connect(str(Warehouse(home).published_path), read_only=True)
    try:
        pair_with_truth(con, truth)
        row = con.execute(
            """
            SELECT
                (SELECT count(*) FROM truth),
                (SELECT count(*) FROM trips),
                (SELECT count(*) FROM pairs
                 WHERE true_id IN (SELECT true_id FROM pairs GROUP BY 1 HAVING count(*) = 1)
                   AND found_id IN (SELECT found_id FROM pairs GROUP BY 1 HAVING count(*) = 1)),
                (SELECT count(*) FROM pairs WHERE label = 'clean'),
                (SELECT count(*) FILTER (WHERE abs(km_err) <= 0.01 AND abs(kwh_err) <= 0.01) FROM pairs
                 WHERE label = 'clean'),
                (SELECT max(abs(kwh_err)) FROM pairs WHERE label = 'clean'),
                (SELECT max(abs(km_err)) FROM pairs WHERE label = 'clean')
            """
        ).fetchone()
    finally:
        con.close()
    n_true, n_found, one_to_one, n_clean, clean_ok, max_kwh, max_km = row
    return {
        "true_trips": n_true,
        "found_trips": n_found,
        "one_to_one_pct": round(100 * one_to_one / n_true, 2),
        "clean_trips": n_clean,
        "clean_within_1pct_pct": round(100 * clean_ok / max(n_clean, 1), 2),
        "clean_max_abs_energy_err_pct": round(100 * (max_kwh or 0), 3),
        "clean_max_abs_distance_err_pct": round(100 * (max_km or 0), 3),
    }


def bench_daily(home: Path, lake: Path, vehicle_id: str) -> dict:
    shutil.rmtree(home / ".build", ignore_errors=True)
    wh = Warehouse(home)
    days = _lake_days(lake, vehicle_id)
    t0 = time.perf_counter()
    with wh.connect() as con:
        n = 0
        for d in days:
            n += build_trips(con, lake, vehicle_id, d, TZ)
            build_segments(con, lake, vehicle_id, d)
    return {"days": len(days), "trips": n, "daily_s": round(time.perf_counter() - t0, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--home", type=Path, default=Path("/tmp/ev-energy-bench"))
    ap.add_argument("--daily", action="store_true", help="also time the day-by-day path")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--repeat",
        action="store_true",
        help="build the vehicle twice on one thread and twice on all; rows that differ in any bit, seconds",
    )
    args = ap.parse_args()
    base = args.home.resolve()
    summary: dict = {}

    one_lake = setup_sim_lake(base / "one", 1, date(2013, 1, 1), date(2014, 12, 31), args.seed)
    vid = _vehicles(one_lake)[0]
    summary["one_vehicle"] = bench_range(base / "one", one_lake, [vid])
    print("one vehicle, two years, one pass:", summary["one_vehicle"], flush=True)
    summary["accuracy_vs_truth"] = accuracy(base / "one", base / "one" / "truth")
    print("accuracy vs truth:", summary["accuracy_vs_truth"], flush=True)
    if args.repeat:
        summary["repeatability"] = repeatability(base / "one", one_lake, vid)
        print("two more builds of the same lake:", summary["repeatability"], flush=True)
    if args.daily:
        summary["one_vehicle_daily"] = bench_daily(base / "one", one_lake, vid)
        print("one vehicle, day by day:", summary["one_vehicle_daily"], flush=True)

    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
