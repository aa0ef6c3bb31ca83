"""Fuzz the ingest: >= 1000 hostile landing zones; no crash, every bad file named, raw files unchanged,
none of the good vehicle's data lost.

    .venv/bin/python bench/fuzz_check.py                       # 1100 cases, ingest stage; 20 full runs
    .venv/bin/python bench/fuzz_check.py --cases 200 --full 5 --seed 3
    .venv/bin/python bench/fuzz_check.py --full 11 --skip-ingest     # only the full runs' sample

Every case (``tests/fuzz/corpus.py``: one good simulated vehicle beside a ``fuzz`` folder holding one
upload of one format mutated one way) runs through the ingest stage directly (``days_with_data`` then
``pipelines.ingest.stage.ingest_vehicle_days``, as ``ev-energy run`` starts, without Dagster: a full run
per case would take hours), and a sample of ``--full`` cases, one per mutation in turn, runs the whole
``ev-energy run`` (exit 0, no traceback, the good vehicle's trips equal to a clean run's). Prints each
failing case and a table per mutation; exits 1 on any crash, unnamed refusal, changed raw file or
good data lost.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fuzz.check import good_telemetry, good_trips, ingest, run_full_case, run_ingest_case
from fuzz.corpus import MUTATIONS, cases, write_seeds


def main() -> int:
    """Run the corpus; print the failures and the table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=1100, help="cases through the ingest stage (default 1100)")
    ap.add_argument(
        "--full", type=int, default=20, help="of them, cases through `ev-energy run` (default 20)"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gigantic-mb", type=int, default=256, help="size of the sparse gigantic files")
    ap.add_argument("--work", type=Path, help="working folder (default: a new temporary folder)")
    ap.add_argument("--skip-ingest", action="store_true", help="only the --full sample of the cases")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="fuzz_check_"))
    seeds = write_seeds(work / "seeds")
    good_root = work / "seeds" / "good"

    clean = work / "clean"
    shutil.rmtree(clean, ignore_errors=True)
    shutil.copytree(good_root, clean / "landing")
    ingest(clean / "landing", clean / "home")
    reference = good_telemetry(clean / "home")
    print(f"work {work}; {len(seeds)} seeds; good vehicle: {reference.height} telemetry rows")

    all_cases = list(cases(good_root, seeds, args.cases, args.seed, args.gigantic_mb))
    stats: dict[str, Counter] = {m: Counter() for m in MUTATIONS}
    started = time.perf_counter()
    for case in [] if args.skip_ingest else all_cases:
        folder = work / "case"
        shutil.rmtree(folder, ignore_errors=True)
        verdict = run_ingest_case(case, folder, reference)
        s = stats[case.mutation]
        s["cases"] += 1
        s["crashes"] += verdict.crash is not None
        s["unnamed"] += bool(verdict.unnamed)
        s["raw changed"] += bool(verdict.raw_changed)
        s["good lost"] += verdict.good_lost
        done = sum(st["cases"] for st in stats.values())
        if done % 50 == 0:
            bad = sum(
                st[c] for st in stats.values() for c in ("crashes", "unnamed", "raw changed", "good lost")
            )
            print(f"  {done} cases, {bad} failing, {time.perf_counter() - started:.0f} s", flush=True)
        if not verdict.ok:
            print(
                f"FAIL {case.name}: crash={verdict.crash is not None} unnamed={verdict.unnamed[:2]} "
                f"raw_changed={verdict.raw_changed[:3]} good_lost={verdict.good_lost}"
            )
            if verdict.crash:
                print("    " + verdict.crash.strip().splitlines()[-1])
    ingest_s = time.perf_counter() - started

    full_stats: Counter = Counter()
    if args.full:
        clean_run = work / "clean_run"
        shutil.rmtree(clean_run, ignore_errors=True)
        shutil.copytree(good_root, clean_run / "landing")
        import os
        import subprocess

        from fuzz.check import run_full_case as _  # noqa: F401  (the same module; keeps the import list short)

        env = {k: v for k, v in os.environ.items() if k != "DAGSTER_HOME"}
        env["EV_ENERGY_START_DATE"] = "2013-01-01"
        subprocess.run(
            [
                str(Path(sys.executable).with_name("ev-energy")),
                "run",
                "--landing",
                str(clean_run / "landing"),
                "--home",
                str(clean_run / "home"),
            ],
            env=env,
            capture_output=True,
            check=True,
        )
        trips = good_trips(clean_run / "home")
        # One case of each mutation in turn, its format rotating (the corpus cycles formats fastest).
        n_fmt, n_mut = len(seeds), len(MUTATIONS)
        picks = [
            (k % n_mut) * n_fmt + (k * 4) % n_fmt + n_fmt * n_mut * (k // n_mut) for k in range(args.full)
        ]
        for case in [all_cases[i] for i in picks if i < len(all_cases)]:
            folder = work / "full"
            shutil.rmtree(folder, ignore_errors=True)
            verdict = run_full_case(case, folder, trips)
            full_stats["cases"] += 1
            full_stats["crashes"] += verdict.crash is not None
            full_stats["good lost"] += verdict.good_lost
            full_stats["raw changed"] += bool(verdict.raw_changed)
            print(f"  full run {case.name}: {'ok' if verdict.ok else 'FAILED'}", flush=True)
            if not verdict.ok:
                print(
                    f"FAIL (full run) {case.name}: {(verdict.crash or '').strip()[-600:]} "
                    f"unnamed={verdict.unnamed[:2]} good_lost={verdict.good_lost}"
                )

    print()
    cols = ["cases", "crashes", "unnamed", "raw changed", "good lost"]
    print(f"{'mutation (ingest stage)':<26}" + "".join(f"{c:>13}" for c in cols))
    total: Counter = Counter()
    for m, s in stats.items():
        total.update(s)
        print(f"{m:<26}" + "".join(f"{s[c]:>13}" for c in cols))
    print(f"{'all':<26}" + "".join(f"{total[c]:>13}" for c in cols))
    print(f"ingest-stage cases: {total['cases']} in {ingest_s:.0f} s")
    if args.full:
        print(
            f"full `ev-energy run` cases: {full_stats['cases']}, crashes {full_stats['crashes']}, "
            f"raw changed {full_stats['raw changed']}, good trips lost {full_stats['good lost']}"
        )
    bad = sum(total[c] for c in cols[1:]) + full_stats["crashes"] + full_stats["good lost"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
