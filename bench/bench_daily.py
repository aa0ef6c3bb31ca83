"""Benchmark: one daily run on a HOME that already holds a history, split into fixed overhead and stages.

The history is ``ev-energy run`` over ``--landing`` (60 days or more; built once per checkout and kept
under ``--work``). Then one new simulated day is added to the landing zone (the first day after the
history that the simulator drives) and, on a fresh copy of the history, the run the morning schedule
launches is timed: ``ev-energy run --start <day before> --end <day>``. Its wall time is split into

- the fixed overhead, measured in a probe process beside it: interpreter start, the libraries
  (dagster, duckdb, pandas, polars), our code and the definitions, the Dagster instance;
- each stage, as the run's own log times it (``STEP_SUCCESS ... in X``);
- the rest: what the run does around its steps (the landing index, Dagster's planning of the
  partitions, the summary).

``--base DIR`` does the same with another checkout's code (``PYTHONPATH=DIR``, this virtualenv), in
the same run, on its own history: the two are printed side by side (``--repeat N``: N runs each,
alternating, the median shown). Prints JSON, then a table.
Target (issue 16): a one-day daily run <= 8 s of pipeline.

    .venv/bin/python bench/bench_daily.py --landing /tmp/sim60/landing --work /tmp/daily
    .venv/bin/python bench/bench_daily.py --landing /tmp/sim60/landing --work /tmp/daily --base /tmp/main_copy
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from datetime import date, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bench_backfill import run_measured  # noqa: E402

# Runs in the checkout under test: the fixed costs of `ev-energy run` before it looks at any data.
PROBE = """
import json, sys, time, warnings
from pathlib import Path
t0 = time.perf_counter()
import dagster, duckdb, pandas, polars
t1 = time.perf_counter()
warnings.filterwarnings("ignore")
import pipelines.cli
from assets.runner import instance_for_run
from assets.definitions import build_definitions
build_definitions()
t2 = time.perf_counter()
with instance_for_run(Path(sys.argv[1])):
    pass
t3 = time.perf_counter()
print(json.dumps({"libraries": t1 - t0, "our code and definitions": t2 - t1, "instance": t3 - t2}))
"""
# ``ev-energy run`` with the checkout's code (the console script would import this checkout's).
RUN = "import sys; from pipelines.cli import main; sys.exit(main())"
STEP = re.compile(r' (\S+) STEP_SUCCESS: Finished execution of step "[^"]+" in (\S+?)\.?$', re.MULTILINE)
PART = re.compile(r"([0-9.]+)(ms|s|m|h)")  # Dagster writes "812ms", "37.6s", "2m9s"


def checkout_env(checkout: Path, home: Path) -> dict[str, str]:
    """The environment of a run of ``checkout``'s code on ``home``."""
    return {**os.environ, "PYTHONPATH": str(checkout), "DAGSTER_HOME": str(home / ".dagster")}


def checkout_run_command(landing: Path, home: Path, *rest: str) -> list[str]:
    """``ev-energy run`` with the code on ``PYTHONPATH`` (:func:`checkout_env`), not the console script's.

    ``-P``: ``python -c`` otherwise puts the working directory before ``PYTHONPATH``, so run from this
    checkout it imported this checkout's code as the base.
    """
    return [sys.executable, "-P", "-c", RUN, "run", "--landing", str(landing), "--home", str(home), *rest]


def link_landing(source: Path, dest: Path) -> None:
    """``dest`` mirrors ``source`` with symbolic links to its files (the source stays read-only)."""
    for path in sorted(source.rglob("*")):
        target = dest / path.relative_to(source)
        if path.is_dir():
            target.mkdir(parents=True, exist_ok=True)
        elif not target.exists():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.symlink_to(path.resolve())


def new_day(landing: Path, work: Path) -> tuple[date, list[Path]]:
    """The first day after the landing's last file date that the simulator drives, simulated under
    ``work/new_day``: (day, its files relative to a landing zone)."""
    from pipelines.simulate import simulate

    stamp = re.compile(r"_(\d{4}-\d{2}-\d{2})\.")
    last = max(date.fromisoformat(m.group(1)) for p in landing.rglob("*") if (m := stamp.search(p.name)))
    out = work / "new_day"
    for offset in range(1, 15):
        day = last + timedelta(days=offset)
        shutil.rmtree(out, ignore_errors=True)
        simulate(out / "landing", out / "truth", start=day, end=day, progress=False)
        files = [p.relative_to(out / "landing") for p in (out / "landing").rglob(f"*{day.isoformat()}*")]
        if files:
            return day, sorted(files)
    raise SystemExit(f"the simulator drove on none of the 14 days after {last}")


def _seconds(text: str) -> float:
    return sum(float(v) * {"ms": 1e-3, "s": 1.0, "m": 60.0, "h": 3600.0}[u] for v, u in PART.findall(text))


def step_times(home: Path, since: float) -> dict[str, float]:
    """Seconds per step of the runs logged under ``home/logs`` after ``since`` (epoch s)."""
    steps: dict[str, float] = {}
    for log in sorted((home / "logs").glob("run-*.log")):
        if log.stat().st_mtime < since:
            continue
        for m in STEP.finditer(log.read_text(encoding="utf-8", errors="replace")):
            steps[m.group(1)] = steps.get(m.group(1), 0.0) + _seconds(m.group(2))
    return steps


def history(checkout: Path, landing: Path, home: Path) -> None:
    """``ev-energy run`` over the whole landing into ``home``, once (kept for the next bench run)."""
    if (home / "warehouse.duckdb").exists():
        return
    shutil.rmtree(home, ignore_errors=True)
    wall, _, rc = run_measured(checkout_run_command(landing, home), checkout_env(checkout, home))
    if rc:
        raise SystemExit(f"the history run of {checkout} failed (exit {rc})")
    print(f"history of {checkout} built in {wall:.1f} s", flush=True)


def measure(checkout: Path, landing: Path, history_home: Path, home: Path, day: date) -> dict:
    """The daily run of ``day`` on a fresh copy of ``history_home``, with the probe's fixed costs."""
    shutil.rmtree(home, ignore_errors=True)
    shutil.copytree(history_home, home, symlinks=True)
    env = checkout_env(checkout, home)
    started = time.perf_counter()
    probe = subprocess.run(
        [sys.executable, "-c", PROBE, str(home)], env=env, cwd=checkout, capture_output=True, text=True
    )
    probe_wall = time.perf_counter() - started
    if probe.returncode:
        raise SystemExit(f"the probe failed in {checkout}:\n{probe.stderr[-2000:]}")
    fixed = json.loads(probe.stdout.strip().splitlines()[-1])
    fixed = {"interpreter": probe_wall - sum(fixed.values()), **fixed}
    since = time.time()
    cmd = checkout_run_command(
        landing, home, "--start", (day - timedelta(days=1)).isoformat(), "--end", day.isoformat()
    )
    wall, peak, rc = run_measured(cmd, env)
    steps = step_times(home, since)
    rest = wall - sum(fixed.values()) - sum(steps.values())
    return {
        "checkout": str(checkout),
        "day": day.isoformat(),
        "exit": rc,
        "wall_s": wall,
        "peak_rss_mib": peak,
        "fixed_s": fixed,
        "steps_s": steps,
        "rest_s": rest,
    }


def table(results: list[dict]) -> str:
    """The results side by side, one column per checkout."""
    rows: list[tuple[str, list[float]]] = [("wall (s)", [r["wall_s"] for r in results])]
    for key in results[0]["fixed_s"]:
        rows.append((f"  fixed: {key}", [r["fixed_s"].get(key, float("nan")) for r in results]))
    steps = sorted({s for r in results for s in r["steps_s"]}, key=lambda s: min(
        list(r["steps_s"]).index(s) if s in r["steps_s"] else 99 for r in results))  # fmt: skip
    for step in steps:
        rows.append((f"  stage: {step}", [r["steps_s"].get(step, 0.0) for r in results]))
    rows.append(("  rest (index, planning, summary)", [r["rest_s"] for r in results]))
    rows.append(("peak RSS, process tree (MiB)", [r["peak_rss_mib"] for r in results]))
    names = ["this checkout", *(["base"] if len(results) > 1 else [])]
    lines = [f"{'one daily run of ' + results[0]['day']:<40}" + "".join(f"{n:>16}" for n in names)]
    lines += [f"{label:<40}" + "".join(f"{v:>16.2f}" for v in values) for label, values in rows]
    if len(results) > 1:
        lines.append(f"{'wall, base / this':<40}{results[1]['wall_s'] / results[0]['wall_s']:>16.2f}x")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--landing", type=Path, required=True, help="the history's landing zone (read-only)")
    ap.add_argument("--work", type=Path, required=True, help="folder for the landing copy and the HOMEs")
    ap.add_argument("--base", type=Path, help="also time this checkout (e.g. a copy of main) side by side")
    ap.add_argument(
        "--repeat", type=int, default=1, help="daily runs per checkout, alternating; the median is shown"
    )
    args = ap.parse_args()

    landing = args.work / "landing"
    checkouts = [("this", REPO), *([("base", args.base.resolve())] if args.base else [])]
    day, files = new_day(args.landing, args.work)
    for rel in files:  # a previous bench run's new day is not part of the history
        (landing / rel).unlink(missing_ok=True)
    link_landing(args.landing.resolve(), landing)
    for name, checkout in checkouts:
        history(checkout, landing, args.work / name / "history")
    for rel in files:
        (landing / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(args.work / "new_day" / "landing" / rel, landing / rel)
    runs: dict[str, list[dict]] = {name: [] for name, _ in checkouts}
    try:
        # Alternating, so a change of the machine's load falls on both columns alike.
        for _ in range(args.repeat):
            for name, checkout in checkouts:
                home = args.work / name / "daily"
                runs[name].append(measure(checkout, landing, args.work / name / "history", home, day))
    finally:
        for rel in files:
            (landing / rel).unlink(missing_ok=True)
    results = [sorted(r, key=lambda x: x["wall_s"])[(len(r) - 1) // 2] for r in runs.values()]
    print(json.dumps(runs, indent=2))
    print(f"median of {args.repeat} run(s) per checkout, by wall time:")
    print(table(results))


if __name__ == "__main__":
    main()
