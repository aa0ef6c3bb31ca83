"""Partition bookkeeping against fleet size: shard-day partitions (date × EV_ENERGY_SHARDS) versus the
vehicle × day scheme they replaced.

    .venv/bin/python bench/bench_partitions.py [--fleets 20 200 2000] [--days 3] [--data-vehicles 2]

For each fleet size N, a landing zone of N vehicle registrations: ``--data-vehicles`` simulated Leafs
with ``--days`` days of uploads, the others a folder with only a ``vehicle.toml`` (registered, nothing
to ingest). On a fresh SQLite Dagster instance it times:

- the landing sensor's first tick (registers N vehicles, requests runs for the ones with data) and a
  second tick with nothing new;
- one vehicle's backfill (``ev-energy run --vehicle V --start A --end B``'s run: one run over
  ``A|shard(V)``..``B|shard(V)``, the vehicle_days job only), and the partitions it recorded;
- the partition keys one asset carries for a year, and the time to list them, in both schemes (the old
  one is built here as a MultiPartitionsDefinition of days × a dynamic vehicle dimension of N keys);
- every key one asset carries from ``EV_ENERGY_START_DATE`` (2013-01-01 here unless set) to today, and
  the time to list them: what the default of ``EV_ENERGY_SHARDS`` is chosen by (docs/deploy.md).

Prints one table with the fleets side by side. Nothing is asserted: figures, not tests.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
import warnings
from datetime import date, timedelta
from pathlib import Path

os.environ.setdefault("EV_ENERGY_START_DATE", "2013-01-01")  # before assets reads it at import
os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")
os.environ.setdefault("EV_ENERGY_INGEST_WORKERS", "1")
# Dagster's beta and deprecation notes on every import: the figures are what this prints.
warnings.filterwarnings("ignore")

import dagster as dg  # noqa: E402 (after the settings and the warnings filter above)

from assets.definitions import build_definitions  # noqa: E402 (after the settings and the warnings filter above)
from assets.jobs import VEHICLE_DAYS_JOB  # noqa: E402 (after the settings and the warnings filter above)
from assets.partitions import VEHICLE, daily_partitions, shard_day_partitions, vehicle_backfill  # noqa: E402 (after the settings and the warnings filter above)
from pipelines.simulate import simulate  # noqa: E402 (after the settings and the warnings filter above)

START = date(2013, 3, 4)
QUIET = {"loggers": {"console": {"config": {"log_level": "CRITICAL"}}}}  # figures only on the terminal


def _landing(root: Path, source: Path, n: int) -> Path:
    """N registrations: the simulated vehicles (hard links of their files) and N − k empty ones."""
    landing = root / f"landing-{n}"
    real = sorted(p.name for p in source.iterdir() if p.is_dir())
    for vehicle_id in real:
        shutil.copytree(source / vehicle_id, landing / vehicle_id, copy_function=os.link)
    toml = (source / real[0] / "vehicle.toml").read_text()
    for i in range(n - len(real)):
        folder = landing / f"car{i:05d}"
        folder.mkdir(parents=True)
        (folder / "vehicle.toml").write_text(toml)
    return landing


def _timed(fn):
    t0 = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - t0


def _old_scheme_keys(instance: dg.DagsterInstance, n: int) -> tuple[int, float]:
    """Vehicle × day over one year with N dynamic vehicles: the keys an asset carried, and listing them."""
    name = f"bench_vehicle_{n}"
    instance.add_dynamic_partitions(name, [f"v{i:05d}" for i in range(n)])
    year = dg.DailyPartitionsDefinition(start_date="2013-01-01", end_date="2014-01-01")
    old = dg.MultiPartitionsDefinition({"date": year, "vehicle": dg.DynamicPartitionsDefinition(name=name)})
    keys, seconds = _timed(lambda: old.get_partition_keys(dynamic_partitions_store=instance))
    return len(keys), seconds


def _new_scheme_keys() -> tuple[int, float]:
    year = dg.DailyPartitionsDefinition(start_date="2013-01-01", end_date="2014-01-01")
    shards = shard_day_partitions.get_partitions_def_for_dimension("shard")
    new = dg.MultiPartitionsDefinition({"date": year, "shard": shards})
    keys, seconds = _timed(new.get_partition_keys)
    return len(keys), seconds


def _all_keys() -> tuple[int, float]:
    """Every key one asset carries, from EV_ENERGY_START_DATE to today, and listing them."""
    keys, seconds = _timed(shard_day_partitions.get_partition_keys)
    return len(keys), seconds


def measure(root: Path, source: Path, n: int, days: int) -> dict[str, float | int]:
    landing = _landing(root, source, n)
    home = root / f"home-{n}"
    defs = build_definitions(landing, home)
    sensor = defs.get_sensor_def("landing_files")
    job = defs.resolve_job_def(VEHICLE_DAYS_JOB)
    out: dict[str, float | int] = {}
    with (
        tempfile.TemporaryDirectory(dir=root) as dagster_home,
        dg.instance_for_test(temp_dir=dagster_home) as inst,
    ):
        resources = defs.resources

        def tick(cursor: str | None):
            context = dg.build_sensor_context(instance=inst, cursor=cursor, resources=resources)
            return sensor.evaluate_tick(context)

        first, out["sensor_first_tick_s"] = _timed(lambda: tick(None))
        for request in first.dynamic_partitions_requests:
            inst.add_dynamic_partitions(VEHICLE, list(request.partition_keys))
        out["registered"] = len(inst.get_dynamic_partitions(VEHICLE))
        out["runs_requested"] = len(first.run_requests)
        _, out["sensor_idle_tick_s"] = _timed(lambda: tick(first.cursor))

        tags, run_config = vehicle_backfill("leaf01", START, START + timedelta(days=days - 1))
        result, out["backfill_s"] = _timed(
            lambda: job.execute_in_process(
                instance=inst, tags=tags, run_config={**run_config, **QUIET}, raise_on_error=False
            )
        )
        out["backfill_ok"] = int(result.success)
        out["runs"] = len(inst.get_runs())
        out["partitions_recorded"] = (
            len(inst.get_materialized_partitions(dg.AssetKey("telemetry_1hz")))
            + len(inst.get_materialized_partitions(dg.AssetKey("trips")))
            + len(inst.get_materialized_partitions(dg.AssetKey("segments")))
        )
        out["old_keys_per_year"], out["old_list_s"] = _old_scheme_keys(inst, n)
    out["new_keys_per_year"], out["new_list_s"] = _new_scheme_keys()
    out["all_keys"], out["all_list_s"] = _all_keys()
    return out


ROWS = [
    ("registered vehicles", "registered", "{:d}"),
    ("sensor: first tick (s)", "sensor_first_tick_s", "{:.2f}"),
    ("sensor: runs requested", "runs_requested", "{:d}"),
    ("sensor: idle tick (s)", "sensor_idle_tick_s", "{:.2f}"),
    ("backfill 1 vehicle (s)", "backfill_s", "{:.1f}"),
    ("backfill succeeded", "backfill_ok", "{:d}"),
    ("Dagster runs", "runs", "{:d}"),
    ("partitions recorded (3 assets)", "partitions_recorded", "{:d}"),
    ("keys/asset/year, date x shard", "new_keys_per_year", "{:d}"),
    ("  listing them (s)", "new_list_s", "{:.3f}"),
    ("keys/asset since the start date", "all_keys", "{:d}"),
    ("  listing them (s)", "all_list_s", "{:.3f}"),
    ("keys/asset/year, vehicle x day", "old_keys_per_year", "{:d}"),
    ("  listing them (s)", "old_list_s", "{:.3f}"),
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fleets", type=int, nargs="+", default=[20, 200, 2000])
    ap.add_argument("--days", type=int, default=3, help="days of uploads of the simulated vehicles")
    ap.add_argument(
        "--data-vehicles", type=int, default=2, help="vehicles with data (the rest register only)"
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-partitions-") as tmp:
        root = Path(tmp)
        source = root / "sim"
        simulate(
            source,
            root / "truth",
            vehicles=args.data_vehicles,
            start=START,
            end=START + timedelta(days=args.days - 1),
            seed=11,
            progress=False,
        )
        # Warm-up on a throwaway fleet: imports (GX, DuckDB's first connection) are not bookkeeping.
        measure(root / "warmup", source, args.data_vehicles, args.days)
        results = {n: measure(root, source, n, args.days) for n in args.fleets}
    shards = shard_day_partitions.get_partitions_def_for_dimension("shard").get_partition_keys()
    print(
        f"shards: {len(shards)} (EV_ENERGY_SHARDS); daily partitions from {daily_partitions.start.date()}; "
        f"{args.data_vehicles} vehicles with {args.days} days of data, the rest registered only"
    )
    print(f"{'fleet size':<32}" + "".join(f"{n:>12d}" for n in args.fleets))
    for label, key, fmt in ROWS:
        print(f"{label:<32}" + "".join(f"{fmt.format(results[n][key]):>12}" for n in args.fleets))
    first, last = args.fleets[0], args.fleets[-1]
    print(
        f"ratio {last}/{first}: backfill {results[last]['backfill_s'] / results[first]['backfill_s']:.2f}x, "
        f"idle tick {results[last]['sensor_idle_tick_s'] / max(results[first]['sensor_idle_tick_s'], 1e-9):.2f}x, "
        f"old-scheme keys {results[last]['old_keys_per_year'] / results[first]['old_keys_per_year']:.0f}x"
    )


if __name__ == "__main__":
    main()
