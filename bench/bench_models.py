"""Benchmark: the model stage's fits (``fit_all``) on one core and on both, side by side in one run.

Reads ``trips`` and ``segments`` from a built HOME's warehouse (a copy, so a running pipeline is not
disturbed), then runs ``fit_all`` as the model stage calls it (k-fold validation included, no
previous outputs: every key is fitted) in a fresh process per configuration:

  serial      workers=1, in-process (what the stage did before)
  process N   the shared worker pool (``pipelines.workers``), N processes, started inside the timing
  thread N    a thread pool of N threads (whether numpy/statsmodels release the GIL enough)
  --base DIR  also the serial run of another checkout (e.g. a copy of main), via ``PYTHONPATH``

Every configuration's tables are compared to the serial one's, to the bit (``check_exact``) and in
the same row order. Prints seconds, the speed-up over serial and whether the tables are identical.

    .venv/bin/python bench/bench_models.py --home /tmp/home2y
    .venv/bin/python bench/bench_models.py --home /tmp/home2y --base /tmp/main_copy --workers 2
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TABLES = ("coefficients", "fits", "screening", "predictions", "accuracy")

CHILD = """
import sys, time, json
from pathlib import Path
import duckdb
t0 = time.perf_counter()
from pipelines.models import api
from pipelines.warehouse.store import read_table
db, out, workers, kind, tables = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
models = {"models": tuple(sys.argv[6].split(","))} if sys.argv[6] else {}
if kind == "thread":
    run = api.parallel.run
    api.parallel.run = lambda tasks, workers, count=None: run(tasks, workers, count, kind="thread")
with duckdb.connect(db, read_only=True) as con:
    trips, segments = read_table(con, "trips"), read_table(con, "segments")
t_import = time.perf_counter() - t0
kw = ({} if kind == "base" else {"workers": workers}) | models
t = time.perf_counter()
res = api.fit_all(trips, segments, None, run_id="bench", code_version="bench", **kw)
t_fit = time.perf_counter() - t
out.mkdir(parents=True, exist_ok=True)
for name in tables.split(","):
    getattr(res, name).to_pickle(out / f"{name}.pkl")
print(json.dumps({"fit_s": t_fit, "import_read_s": t_import, "trips": len(trips), "segments": len(segments)}))
"""


def run_config(db: Path, out: Path, workers: int, kind: str, code: Path, models: str) -> dict:
    """One ``fit_all`` in a fresh process running the checkout ``code``; its figures (JSON)."""
    env = {**os.environ, "PYTHONPATH": str(code)}
    args = [sys.executable, "-c", CHILD, str(db), str(out), str(workers), kind, ",".join(TABLES), models]
    res = subprocess.run(args, env=env, capture_output=True, text=True, cwd=code)
    if res.returncode:
        sys.exit(f"{kind} x{workers} failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def same_tables(a: Path, b: Path) -> str:
    """'identical', or the first table that differs and how."""
    import pandas as pd

    for name in TABLES:
        x, y = pd.read_pickle(a / f"{name}.pkl"), pd.read_pickle(b / f"{name}.pkl")
        try:
            pd.testing.assert_frame_equal(x, y, check_exact=True)
        except AssertionError as exc:
            return f"{name} differs: {str(exc).splitlines()[0:3]}"
    return "identical"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--home", type=Path, required=True, help="a HOME with a built warehouse.duckdb")
    ap.add_argument("--workers", type=int, nargs="+", default=[2], help="worker counts to compare")
    ap.add_argument("--base", type=Path, help="another checkout whose serial fit_all is measured too")
    ap.add_argument("--no-threads", action="store_true", help="skip the thread-pool configurations")
    ap.add_argument(
        "--models", nargs="+", default=[], help="fit only these models (default: all, as the stage does)"
    )
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="bench_models_"))
    db = work / "warehouse.duckdb"
    shutil.copy(args.home / "warehouse.duckdb", db)
    configs = [("serial", 1, "serial", REPO)]
    if args.base:
        configs.insert(0, ("base (serial)", 1, "base", args.base))
    for w in args.workers:
        configs.append((f"process x{w}", w, "process", REPO))
        if not args.no_threads:
            configs.append((f"thread x{w}", w, "thread", REPO))
    rows = []
    for label, w, kind, code in configs:
        out = work / label.replace(" ", "_").replace("(", "").replace(")", "")
        res = run_config(db, out, w, kind, code, ",".join(args.models))
        rows.append((label, res, out))
        print(f"{label}: {json.dumps(res)}", flush=True)
    serial = next(r for r in rows if r[0] == "serial")
    print(f"\n{serial[1]['trips']} trips, {serial[1]['segments']} segments")
    print(f"{'configuration':<16}{'fit_all s':>11}{'vs serial':>11}  tables vs serial")
    for label, res, out in rows:
        same = "-" if out == serial[2] else same_tables(serial[2], out)
        print(f"{label:<16}{res['fit_s']:>11.1f}{serial[1]['fit_s'] / res['fit_s']:>10.2f}x  {same}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
