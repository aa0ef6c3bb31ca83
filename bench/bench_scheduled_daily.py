"""Benchmark: the daily run as the schedule launches it, on Dagster's multiprocess executor.

``ev-energy run`` runs its steps in its own process. The daemon's runs do not: a scheduled or
UI-launched run executes each step in a fresh process (``EV_ENERGY_EXECUTOR``'s default,
``multiprocess``), and each of those processes loads the code location before its step starts.
This script times that path: on a copy of a finished history HOME, with one new day in the landing
zone, it executes the schedule's own run requests (``assets.schedules.daily_run_requests``: the
``vehicle_days_job`` of each shard with vehicles) and then the ``models_job`` the
``models_after_vehicle_days`` sensor requests, through ``dagster.execute_job`` on the instance of that
HOME. This checkout and ``--base`` (``PYTHONPATH``, this virtualenv) alternate, a fresh copy each
time; printed side by side: the wall of each run and of the whole, the steps' own times and the
peak PSS of the process tree (the driver, its fork server, the steps).

    .venv/bin/python bench/bench_scheduled_daily.py --history H --landing L --day 2015-01-04 \\
        --base /tmp/main_copy --repeat 2

``--history``: a HOME that ``ev-energy run`` built over ``--landing`` without ``--day`` (e.g. the one
``bench/bench_daily.py`` keeps under its ``--work``); ``--landing``: the landing zone with ``--day``'s
uploads in it.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import dagster as dg

REPO = Path(__file__).resolve().parents[1]

STEP = re.compile(r'Finished execution of step "(\w+)" in ([0-9.]+)(ms|s)')


def vehicle_days_job() -> dg.JobDefinition:
    """The job of the schedule's runs; a reconstructable target, which each step's process imports."""
    from assets.definitions import defs

    return defs.get_job_def("vehicle_days")


def models_job() -> dg.JobDefinition:
    """The job the models_after_vehicle_days sensor requests."""
    from assets.definitions import defs

    return defs.get_job_def("models")


def drive(day: str) -> dict:
    """In the measured process: the schedule's requests for ``day`` (every vehicle of the landing
    zone, as the landing sensor registers them), then the models run."""
    from datetime import date, timedelta

    import dagster as dg

    from assets.schedules import daily_run_requests
    from pipelines import settings
    from pipelines.layout import LandingLayout

    started = time.perf_counter()
    instance = dg.DagsterInstance.get()
    vehicles = LandingLayout(settings.landing_dir()).vehicle_ids()
    requests = daily_run_requests(vehicles, date.fromisoformat(day) + timedelta(days=1))
    runs, steps, ok = [], {}, True
    targets = [(vehicle_days_job, r.run_config, r.tags) for r in requests] + [(models_job, {}, {})]
    for target, run_config, tags in targets:
        t = time.perf_counter()
        result = dg.execute_job(
            dg.reconstructable(target), instance=instance, run_config=run_config, tags=tags
        )
        runs.append(round(time.perf_counter() - t, 2))
        ok = ok and result.success
        for event in instance.all_logs(result.run_id):
            m = STEP.search(event.message or "")
            if m:
                steps[m.group(1)] = round(float(m.group(2)) / (1000 if m.group(3) == "ms" else 1), 2)
    return {
        "success": ok,
        "runs_s": runs,
        "steps_s": steps,
        "driver_s": round(time.perf_counter() - started, 2),
    }


def measure(checkout: Path, history: Path, landing: Path, day: str, home: Path) -> dict:
    """One scheduled daily of ``checkout``'s code on a fresh copy of ``history``."""
    # Here, not at the top: the driver and the steps import this module too, and must find only the
    # measured checkout's code first on their path.
    from bench_backfill import _tree_rss_mib

    shutil.rmtree(home, ignore_errors=True)
    shutil.copytree(history, home, symlinks=True)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(checkout), str(REPO / "bench")]),
        "EV_ENERGY_HOME": str(home),
        "EV_ENERGY_LANDING": str(landing),
        "DAGSTER_HOME": str(home / ".dagster"),
    }
    code = f"import json, bench_scheduled_daily as b; print(json.dumps(b.drive({day!r})))"
    t = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, "-P", "-W", "ignore", "-c", code],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    peak = [0.0]

    def sample() -> None:  # the PSS of the driver, its fork server and the steps, every 0.5 s
        while proc.poll() is None:
            peak[0] = max(peak[0], _tree_rss_mib(proc.pid))
            time.sleep(0.5)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    stdout, stderr = proc.communicate()
    wall = time.perf_counter() - t
    sampler.join()
    if proc.returncode:
        raise SystemExit(f"the scheduled daily of {checkout} failed:\n{stderr[-3000:]}")
    measured = json.loads(stdout.strip().splitlines()[-1])
    return {"wall_s": round(wall, 2), "peak_pss_mib": round(peak[0]), **measured}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--history", type=Path, required=True, help="a finished HOME without --day (read only)")
    ap.add_argument("--landing", type=Path, required=True, help="the landing zone with --day's uploads")
    ap.add_argument("--day", required=True, help="the new day (YYYY-MM-DD)")
    ap.add_argument("--work", type=Path, default=Path("/tmp/bench_scheduled_daily"), help="the HOME copies")
    ap.add_argument("--base", type=Path, help="another checkout, side by side")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    checkouts = {"this checkout": REPO, **({"base": args.base.resolve()} if args.base else {})}
    results: dict[str, list[dict]] = {name: [] for name in checkouts}
    for _ in range(args.repeat):
        for name, checkout in checkouts.items():
            home = args.work / name.replace(" ", "_")
            results[name].append(measure(checkout, args.history, args.landing, args.day, home))
    print(json.dumps(results, indent=2))
    names = list(checkouts)
    median = {n: statistics.median(r["wall_s"] for r in results[n]) for n in names}
    print(
        f"median of {args.repeat} scheduled daily run(s) (multiprocess executor)"
        + "".join(f"{n:>16}" for n in names)
    )
    print(f"{'wall, both runs (s)':58}" + "".join(f"{median[n]:>16.2f}" for n in names))
    peaks = {n: max(r["peak_pss_mib"] for r in results[n]) for n in names}
    print(f"{'peak PSS of the process tree (MiB)':58}" + "".join(f"{peaks[n]:>16}" for n in names))
    for step in sorted({s for n in names for r in results[n] for s in r["steps_s"]}):
        values = {n: statistics.median(r["steps_s"].get(step, 0.0) for r in results[n]) for n in names}
        print(f"{'  step ' + step + ' (s)':58}" + "".join(f"{values[n]:>16.2f}" for n in names))
    if args.base:
        print(f"{'wall, base / this':58}{median['base'] / median['this checkout']:>15.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
