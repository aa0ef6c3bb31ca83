"""Backfill benchmark: the two-year vehicle from raw dumps to published tables, through Dagster.

Prints, side by side in one run: the whole backfill (wall time, runs launched, partitions per run),
one daily run of one vehicle-day, and their ratio. Target (issue 7): the backfill under 5 minutes on
2 cores. Reuses simulated data when --landing already holds it.

    .venv/bin/python bench/bench_backfill.py                       # simulates the default first
    .venv/bin/python bench/bench_backfill.py --landing data/landing
"""

from __future__ import annotations

import argparse
import tempfile
import time
from datetime import date, timedelta
from pathlib import Path

import dagster as dg


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--landing", type=Path, help="an existing landing zone (default: simulate one)")
    parser.add_argument("--start", type=date.fromisoformat, default=date(2013, 1, 1))
    parser.add_argument("--end", type=date.fromisoformat, default=date(2014, 12, 31))
    args = parser.parse_args()

    from assets.runner import run_pipeline
    from pipelines.landing import days_with_data

    work = Path(tempfile.mkdtemp(prefix="bench_backfill_"))
    landing = args.landing
    if landing is None or not landing.exists():
        from pipelines.simulate import simulate

        landing = landing or work / "landing"
        started = time.perf_counter()
        simulate(landing, work / "truth", start=args.start, end=args.end, progress=False)
        print(f"simulated {args.start}..{args.end} in {time.perf_counter() - started:.1f} s")

    home = work / "home"
    with dg.instance_for_test() as instance:
        started = time.perf_counter()
        outcome = run_pipeline(landing, home, instance=instance)
        backfill_s = time.perf_counter() - started
        runs = instance.get_runs()
        partitions = outcome.vehicle_days

        # One daily run as the schedule launches it (a day and the day before), on the last day with data.
        last = max(max(days) for days in days_with_data(landing, home, None).values())
        started = time.perf_counter()
        run_pipeline(landing, home, start=last - timedelta(days=1), end=last, instance=instance)
        daily_s = time.perf_counter() - started

    print()
    print(f"{'measure':<44}{'value':>14}")
    print(f"{'backfill wall time (s)':<44}{backfill_s:>14.1f}")
    print(f"{'runs launched by the backfill':<44}{len(runs):>14d}")
    print(f"{'vehicle-day partitions in the backfill':<44}{partitions:>14d}")
    print(f"{'partitions per second':<44}{partitions / backfill_s:>14.1f}")
    print(f"{'daily run (2 vehicle-days + models) (s)':<44}{daily_s:>14.1f}")
    print(f"{'backfill / daily run':<44}{backfill_s / daily_s:>14.1f}")
    print(f"{'target: backfill under 300 s':<44}{'met' if backfill_s < 300 else 'NOT met':>14}")
    print(f"(outputs in {work})")


if __name__ == "__main__":
    main()
