"""Analysts read the warehouse while the pipeline writes it: 0 errors on either side, only whole versions.

    .venv/bin/python bench/readers_check.py                    # 6 simulated days, 3 writes
    .venv/bin/python bench/readers_check.py --days 10 --readers 3

Simulates a landing zone and lets it grow as uploads would: the first run backfills the first third
of the days, then each later `ev-energy run` follows a new upload of days (as the sensor requests) and
the last one backfills the whole range again. Meanwhile ``--readers`` analyst processes
(``tests/warehouse/reader_proc.py``: one holding a read-only connection, the others opening a new one
for every query) query ``HOME/warehouse.duckdb`` in a loop. A query sees a whole published version
when every query that saw the same ``published_at`` saw the same trips count, segments count and
segment energy (a half-written copy would differ), and the versions a fresh reader sees never go back.
Prints the queries, the versions seen and the errors of both sides; exits 1 on any error.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import date, timedelta
from pathlib import Path

from pipelines.layout import HomeLayout
from pipelines.simulate import simulate

READER = Path(__file__).resolve().parents[1] / "tests" / "warehouse" / "reader_proc.py"


def consistent(states: list[list]) -> tuple[int, int]:
    """(versions seen, versions seen with more than one content): a version is its ``published_at``."""
    by_version: dict[str, set[tuple]] = {}
    for s in states:
        by_version.setdefault(str(s[0]), set()).add(tuple(s[1:]))
    return len(by_version), sum(len(v) > 1 for v in by_version.values())


def main() -> int:
    """Run the writers and the readers; print the figures."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--days", type=int, default=6, help="simulated days (default 6)")
    ap.add_argument("--readers", type=int, default=2, help="analyst processes (default 2: held + fresh)")
    ap.add_argument("--work", type=Path)
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="readers_check_"))
    full, landing, home = work / "full", work / "landing", work / "home"
    first = date(2013, 6, 3)
    days = [first + timedelta(days=i) for i in range(args.days)]
    if not full.exists():
        simulate(full, work / "truth", start=days[0], end=days[-1], seed=2, progress=False)
    [vehicle] = [p.name for p in full.iterdir() if p.is_dir()]

    def upload(until: date) -> None:
        (landing / vehicle).mkdir(parents=True, exist_ok=True)
        for path in (full / vehicle).iterdir():
            day = next((d for d in days if d.isoformat() in path.name), None)
            if (day is None or day <= until) and not (landing / vehicle / path.name).exists():
                shutil.copy2(path, landing / vehicle / path.name)

    env = {k: v for k, v in os.environ.items() if k != "DAGSTER_HOME"}
    env["EV_ENERGY_START_DATE"] = "2013-01-01"
    ev = str(Path(sys.executable).with_name("ev-energy"))
    writer_errors: list[str] = []

    def run(*extra: str) -> None:
        started = time.perf_counter()
        cmd = [ev, "run", "--landing", str(landing), "--home", str(home), *extra]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        print(
            f"  write: ev-energy run {' '.join(extra) or '(all days)'}: exit {proc.returncode}, "
            f"{time.perf_counter() - started:.0f} s"
        )
        if proc.returncode != 0 or "Traceback" in proc.stdout + proc.stderr:
            writer_errors.append(proc.stdout[-2000:] + proc.stderr[-2000:])

    third = max(1, args.days // 3)
    upload(days[third - 1])
    run()  # the first backfill: the warehouse exists from here on
    modes = ["held"] + ["fresh"] * (args.readers - 1)
    readers = [
        subprocess.Popen(
            [sys.executable, str(READER), str(HomeLayout(home).warehouse), mode],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for mode in modes
    ]
    results = []
    try:
        for r in readers:
            assert r.stdout is not None and r.stdout.readline().strip() == "ready"
        for k in range(third, args.days, third):
            # A new upload: the sensor would request its days and the day before.
            upload(days[min(k + third, args.days) - 1])
            run("--vehicle", vehicle, "--start", days[k - 1].isoformat(), "--end", days[-1].isoformat())
        run()  # a backfill of the whole history
        time.sleep(0.5)
        for r in readers:
            out, _err = r.communicate("stop\n", timeout=120)
            results.append(json.loads(out.strip().splitlines()[-1]))
    finally:
        for r in readers:
            if r.poll() is None:
                r.kill()
                r.wait()

    print()
    total_queries = total_errors = mixed_total = 0
    for mode, res in zip(modes, results, strict=True):
        versions, mixed = consistent(res["states"])
        seen = [s[0] for s in res["states"]]
        backwards = sum(b < a for a, b in itertools.pairwise(seen) if a and b)
        total_queries += len(res["states"]) + len(res["errors"])
        total_errors += len(res["errors"])
        mixed_total += mixed + backwards
        print(
            f"reader ({mode:<5}): {len(res['states']):>6} queries, {len(res['errors'])} errors, "
            f"{versions} published versions seen, {mixed} with two contents, {backwards} steps back"
        )
        for e in res["errors"][:5]:
            print(f"    {e}")
    print(f"{'reader queries during writes':<36}{total_queries:>8}")
    print(f"{'reader errors (want 0)':<36}{total_errors:>8}")
    print(f"{'writer errors (want 0)':<36}{len(writer_errors):>8}")
    print(f"{'half or mixed versions seen (want 0)':<36}{mixed_total:>8}")
    for e in writer_errors:
        print(e)
    return 1 if total_errors or writer_errors or mixed_total else 0


if __name__ == "__main__":
    sys.exit(main())
