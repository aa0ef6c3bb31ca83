"""Fleet benchmark: separately simulated vehicles through ``ev-energy run``, cost per vehicle-day.

The fleet is simulated, not cloned: ``pipelines.simulate`` gives each vehicle its own car (mass,
drag, tyres, heater or heat pump, battery health: ``vehicle.fleet_params``), its own home, routes
and drivers. On top of that each vehicle joins the fleet on its own day (its first upload), and
the heat-pump cars declare the AZE0 profile in ``vehicle.toml`` (``pipelines/vehicles/profiles.py``),
the others the 2012 ZE0. Sub-fleets of the first 1, 5 and 20 vehicles (``--sizes``) each run
``ev-energy run`` into a fresh HOME, in one run of this script; printed side by side: wall time,
vehicle-days with data, seconds per vehicle-day, its ratio to the one-vehicle fleet, and the peak RSS
of the whole process tree. Targets (issue 16): 20 vehicles cost <= 20x one (per vehicle-day cost flat),
peak RSS <= 1 GiB and flat in vehicle-days.

    .venv/bin/python bench/bench_fleet.py                         # 20 vehicles x 21 days: a few minutes
    .venv/bin/python bench/bench_fleet.py --days 365               # the full size: 20 vehicles x 1 year
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from datetime import date, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bench_backfill import EV_ENERGY, run_measured  # noqa: E402

HEAT_PUMP_MODEL = "nissan_leaf_2014"  # the AZE0 (2013-17) profile: its cars came with a heat pump


def make_fleet(root: Path, vehicles: int, start: date, days: int, seed: int) -> Path:
    """Simulate the fleet into ``root/landing``; each vehicle's uploads start on its own day."""
    import polars as pl

    from pipelines.simulate import simulate

    landing, truth = root / "landing", root / "truth"
    end = start + timedelta(days=days - 1)
    t = time.perf_counter()
    summary = simulate(landing, truth, vehicles=vehicles, start=start, end=end, seed=seed, progress=False)
    print(f"simulated {vehicles} vehicles x {days} days in {time.perf_counter() - t:.0f} s: {summary}")
    cars = pl.read_parquet(truth / "vehicles.parquet") if (truth / "vehicles.parquet").exists() else None
    for k in range(vehicles):
        vid = f"leaf{k + 1:02d}"
        folder = landing / vid
        joined = start + timedelta(days=(k * days) // (3 * vehicles))  # the last joins a third of the way in
        for f in folder.iterdir():
            stamp = f.name.removeprefix(f"{vid}_")[:10]
            if f.name != "vehicle.toml" and stamp < joined.isoformat():
                f.unlink()
        if cars is not None and "heater" in cars.columns:
            heater = cars.filter(pl.col("vehicle_id") == vid)["heater"].to_list()
            if heater and heater[0] == "heat_pump":
                toml = folder / "vehicle.toml"
                toml.write_text(
                    toml.read_text().replace('model = "nissan_leaf_2012"', f'model = "{HEAT_PUMP_MODEL}"')
                )
    return landing


def sub_fleet(landing: Path, root: Path, n: int) -> Path:
    """A landing zone of the first ``n`` vehicles (symbolic links to their folders)."""
    sub = root / f"landing_{n}"
    shutil.rmtree(sub, ignore_errors=True)
    sub.mkdir(parents=True)
    for k in range(n):
        (sub / f"leaf{k + 1:02d}").symlink_to(landing / f"leaf{k + 1:02d}")
    return sub


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", type=int, default=20, help="vehicles simulated (the largest fleet)")
    ap.add_argument("--days", type=int, default=21, help="days simulated per vehicle (365: one year)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 5, 20], help="fleet sizes to run")
    ap.add_argument("--start", type=date.fromisoformat, default=date(2014, 1, 1))
    ap.add_argument("--seed", type=int, default=16)
    ap.add_argument("--work", type=Path, help="keep (and reuse) the fleet and HOMEs here")
    args = ap.parse_args()
    if max(args.sizes) > args.vehicles:
        ap.error("--sizes cannot exceed --vehicles")

    from pipelines.landing import days_with_data

    work = args.work or Path(tempfile.mkdtemp(prefix="bench_fleet_"))
    landing = work / "landing"
    stamp = work / "fleet.txt"
    key = f"{args.vehicles} {args.days} {args.start} {args.seed}"
    if not (landing.exists() and stamp.exists() and stamp.read_text() == key):
        shutil.rmtree(landing, ignore_errors=True)
        shutil.rmtree(work / "truth", ignore_errors=True)
        make_fleet(work, args.vehicles, args.start, args.days, args.seed)
        stamp.write_text(key)

    rows = []
    for n in args.sizes:
        sub = sub_fleet(landing, work, n)
        home = work / f"home_{n}"
        shutil.rmtree(home, ignore_errors=True)
        vdays = sum(len(d) for d in days_with_data(sub, home, None).values())
        env = {**os.environ, "DAGSTER_HOME": str(home / ".dagster")}
        wall, rss, rc = run_measured([str(EV_ENERGY), "run", "--landing", str(sub), "--home", str(home)], env)
        rows.append((n, vdays, wall, rss, rc))
        print(f"{n} vehicles: {vdays} vehicle-days in {wall:.1f} s ({wall / vdays:.3f} s each), "
              f"peak RSS {rss:.0f} MiB, exit {rc}", flush=True)  # fmt: skip

    base = rows[0][2] / rows[0][1]
    print()
    print(
        f"{'vehicles':>9}{'vehicle-days':>14}{'wall s':>10}{'s / vehicle-day':>17}{'vs 1st':>9}{'peak RSS MiB':>14}"
    )
    for n, vdays, wall, rss, rc in rows:
        per = wall / vdays
        flag = "" if rc == 0 else f"  (exit {rc})"
        print(f"{n:>9}{vdays:>14}{wall:>10.1f}{per:>17.3f}{per / base:>8.2f}x{rss:>14.0f}{flag}")
    n, _, wall, _, _ = rows[-1]
    ratio = wall / (rows[0][2] * n / rows[0][0])
    print(f"{n}-vehicle run / ({n} x the {rows[0][0]}-vehicle run): {ratio:.2f} (target <= 1)")
    print(f"(fleet and HOMEs in {work})")


if __name__ == "__main__":
    main()
