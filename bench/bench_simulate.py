"""Benchmark of the simulator: the default two-year vehicle at 1 Hz, and frames per second at full rate.

    .venv/bin/python bench/bench_simulate.py [--full-days 3] [--skip-1hz]

Writes into a temporary folder that is removed afterwards. Target: the two-year default under 60 s
on 2 cores.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from datetime import date, timedelta
from pathlib import Path

import polars as pl

from pipelines.simulate import simulate


def _size_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--full-days", type=int, default=3)
    ap.add_argument("--skip-1hz", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    try:
        if not args.skip_1hz:
            t0 = time.perf_counter()
            s = simulate(tmp / "land", tmp / "truth", progress=False)
            dt = time.perf_counter() - t0
            tr = pl.read_parquet(tmp / "truth" / "trips.parquet")
            fl = pl.read_parquet(tmp / "truth" / "faults.parquet")
            share = tr["regen_kwh"] / tr["traction_kwh"]
            print(
                f"default 2013-2014 at 1 Hz: {dt:.1f} s, {s.frames / dt:,.0f} frames/s, {_size_mb(tmp / 'land'):.0f} MB"
            )
            print(f"  {s}")
            print(
                f"  km {s.km:,.0f}, driving days {s.driving_days}, trips {s.trips}, "
                f"Wh/km {tr['energy_kwh'].sum() / tr['distance_km'].sum() * 1000:.0f}"
            )
            print(
                f"  regen share per trip: mean {share.mean():.3f}, p99 {share.quantile(0.99):.3f}, max {share.max():.3f}"
            )
            print(f"  labels {dict(tr['label'].value_counts().iter_rows())}")
            print(f"  faults {dict(fl['kind'].value_counts().sort('kind').iter_rows())}")
            lapsed = fl.filter(pl.col("kind") == "time_lapse")["trip_id"].n_unique() / tr.height
            print(f"  trips with a time lapse > 3 s: {lapsed:.1%}")
            shutil.rmtree(tmp / "land")
        start = date(2013, 3, 4)
        t0 = time.perf_counter()
        s = simulate(
            tmp / "full",
            tmp / "truth_full",
            start=start,
            end=start + timedelta(days=args.full_days - 1),
            rate="full",
            progress=False,
        )
        dt = time.perf_counter() - t0
        print(
            f"full rate, {args.full_days} days: {dt:.1f} s, {s.frames:,} frames, {s.frames / dt:,.0f} frames/s, "
            f"{_size_mb(tmp / 'full'):.0f} MB"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
