"""A simulated fleet end to end: in-process on local disk vs the cluster engine on the same machine.

    .venv/bin/python bench/cluster_vs_local.py [--vehicles 20] [--days 3] [--workers 2]

Simulates the fleet once, then runs it twice and prints both timings side by side, and whether the two
warehouses agree table by table (``pipelines.integrity.compare_homes``: trips and segments to the bit,
the model tables to ``--rtol``, default 0 = to the bit):

- **local**: ``ev-energy run`` (``assets.runner.run_pipeline``): in-process, SQLite instance, HOME on disk.
- **cluster**: a Postgres instance, the daemon's QueuedRunCoordinator, CeleryRunLauncher over Redis to
  ``--workers`` worker processes, the lake and ``published/`` on moto's S3 server, the warehouse local
  (``tests/cluster.py``: one vehicle_days run per shard (``pipelines.fleet.shard_runs``), then the models run, as ``ev-energy run`` does).
  Its time runs from the first ``dagster job launch`` to the end of the last run; the servers' start-up
  is shown apart.

Needs redis-server and PostgreSQL (Debian packages; ``scripts/test.sh`` installs them as root).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from datetime import date, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))  # the servers and the cluster helpers the tests use

from cluster import cluster_env, run_fleet, running_cluster  # noqa: E402
from services import postgres_server, redis_server, s3_server, temp_root  # noqa: E402

from assets.runner import run_pipeline  # noqa: E402
from pipelines import settings  # noqa: E402
from pipelines.integrity import compare_homes  # noqa: E402
from pipelines.simulate import simulate  # noqa: E402

BUCKET = "ev-energy-bench"
MODEL_TABLES = ("screening", "fits", "coefficients", "predictions", "accuracy")


def main() -> int:
    warnings.filterwarnings("ignore")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", type=int, default=20)
    ap.add_argument("--days", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="Celery worker processes (default 2: the cores)")
    ap.add_argument("--start", type=date.fromisoformat, default=date(2013, 3, 4))
    ap.add_argument(
        "--rtol",
        type=float,
        default=0.0,
        help="relative tolerance of the model tables' floats (default 0: bits); trips and segments always bits",
    )
    args = ap.parse_args()
    start, end = args.start, args.start + timedelta(days=args.days - 1)

    with tempfile.TemporaryDirectory(prefix="ev-energy-bench-") as tmp:
        work = Path(tmp)
        landing = work / "landing"
        simulate(
            landing, work / "truth", vehicles=args.vehicles, start=start, end=end, seed=3, progress=False
        )
        vehicles = sorted(p.name for p in landing.iterdir() if p.is_dir())
        os.environ["EV_ENERGY_INGEST_WORKERS"] = "1"  # the same one-process ingest on both sides

        os.environ["DAGSTER_HOME"] = str(work / "local-dagster")
        t0 = time.perf_counter()
        local = run_pipeline(landing, work / "local")
        local_s = time.perf_counter() - t0
        if not local.success:
            print("the local run failed", file=sys.stderr)
            return 1

        t0 = time.perf_counter()
        with (
            temp_root() as root,
            redis_server(root) as broker,
            postgres_server(root) as pg,
            s3_server(root) as s3,
        ):
            s3.make_bucket(BUCKET)
            servers_s = time.perf_counter() - t0
            env = cluster_env(work / "cluster", landing, broker, pg, s3, BUCKET)
            os.environ.update({k: env[k] for k in env if k.startswith(("DAGSTER_", "EV_ENERGY_", "AWS_"))})
            (work / "cluster").mkdir()
            t0 = time.perf_counter()
            with running_cluster(env, work / "cluster", workers=args.workers) as cluster:
                up_s = time.perf_counter() - t0
                runs, cluster_s = run_fleet(cluster, dict.fromkeys(vehicles, (start, end)))
            ok = all(r.status.value == "SUCCESS" for r in runs)
            remote = settings.home_location(env["EV_ENERGY_HOME"])
            differ = compare_homes(work / "local", remote, tables=("trips", "segments"))
            differ |= compare_homes(work / "local", remote, tables=MODEL_TABLES, rtol=args.rtol)

    vehicle_days = args.vehicles * args.days
    print(f"fleet: {args.vehicles} vehicles x {args.days} days ({start}..{end}), {vehicle_days} vehicle-days")
    print(f"{'':<34}{'local':>12}{'cluster':>12}{'ratio':>9}")
    print(
        f"{'end to end, s':<34}{local_s:>12.1f}{cluster_s:>12.1f}{cluster_s / local_s:>9.2f}"
        f"   (cluster: {len(runs)} runs on {args.workers} Celery workers, {'all' if ok else 'NOT all'} succeeded)"
    )
    print(f"{'per vehicle-day, s':<34}{local_s / vehicle_days:>12.2f}{cluster_s / vehicle_days:>12.2f}")
    print(f"{'cluster set-up (not counted), s':<34}{'':>12}{servers_s + up_s:>12.1f}")
    for table, (n_a, n_b, d) in differ.items():
        rtol = args.rtol if table in MODEL_TABLES else 0.0
        verdict = "identical" if d == 0 else f"{d} rows differ"
        print(f"  {table:<13} {n_a:>7} rows | {n_b:>7} rows | {verdict} (rtol {rtol:g})")
    return 0 if ok and all(d == 0 for _, _, d in differ.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
