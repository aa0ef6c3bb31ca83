"""Backfill benchmark: raw dumps to published tables through ``ev-energy run``, per ingest worker count.

For each ``--workers`` value, in one run of this script and on the same landing zone: the whole
backfill into a fresh HOME (wall time of the command, peak RSS summed over its process tree), then
one daily run as the schedule launches it (the last day with data and the day before), then the
same daily run again with nothing new (the fixed cost of a run). Figures side by side, with the
ratio to the first column. Targets (issue 16): the two-year default <= 60 s, a daily run <= 8 s,
peak RSS <= 1 GiB. Reuses simulated data when --landing already holds it.

    .venv/bin/python bench/bench_backfill.py                              # simulates the default first
    .venv/bin/python bench/bench_backfill.py --landing /tmp/sim/landing --workers 1 2
    .venv/bin/python bench/bench_backfill.py --landing /tmp/sim/landing --stage-days 120   # the stage alone
    .venv/bin/python bench/bench_backfill.py --landing /tmp/sim/landing --workers 2 --base /tmp/main_copy

``--base DIR`` adds the same columns for another checkout's code, run after this one's in the same
invocation; each column also shows the backfill's seconds per step (from its run log) and the rest.

``--stage-days N`` times only the telemetry stage (``ingest_vehicle_days``: index, build, GX, write)
over the first N vehicle-days, once per worker count, fresh HOME each, in this process: the part
the pool changes, without Dagster's per-partition bookkeeping and the other stages around it.
With ``--base DIR`` each timing runs in a fresh process instead, this checkout's code and then the
other checkout's (``PYTHONPATH=DIR``, ``python -P``, this virtualenv; a fresh HOME each), alternating
``--repeat`` times, and the table gives both and their ratio:

    .venv/bin/python bench/bench_backfill.py --landing L --stage-days 200 --workers 2 --base /tmp/main_copy --repeat 3
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from datetime import date, timedelta
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EV_ENERGY = Path(sys.executable).with_name("ev-energy")


def _pss_kib(pid: int) -> int:
    """Proportional set size of a process (KiB): its pages, shared ones split among their users."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def tree_pss_kib(pid: int) -> dict[int, tuple[int, int]]:
    """``pid`` and every process below it: {pid: (parent pid, PSS KiB)}, read from /proc."""
    children: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        children.setdefault(ppid, []).append(int(d.name))
    tree: dict[int, tuple[int, int]] = {}
    todo = [(pid, 0)]
    while todo:
        p, parent = todo.pop()
        tree[p] = (parent, _pss_kib(p))
        todo += [(c, p) for c in children.get(p, [])]
    return tree


def _tree_rss_mib(pid: int) -> float:
    """Memory (MiB) of ``pid`` and every process below it, from /proc: the sum of their PSS, so the
    pages a forkserver shares with its workers are counted once, not once per process."""
    return sum(kib for _, kib in tree_pss_kib(pid).values()) / 1024


def run_measured(
    args: list[str],
    env: dict[str, str],
    every: float = 0.1,
    on_sample: Callable[[float, dict[int, tuple[int, int]]], None] | None = None,
) -> tuple[float, float, int]:
    """(wall s, peak RSS MiB of the process tree, exit code) of one command, sampled every ``every``
    seconds; ``on_sample`` is given each sample as it is taken: the tree's MiB and its processes
    (``tree_pss_kib``)."""
    started = time.perf_counter()
    proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    peak = 0.0
    stop = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not stop.is_set():
            tree = tree_pss_kib(proc.pid)
            mib = sum(kib for _, kib in tree.values()) / 1024
            peak = max(peak, mib)
            if on_sample is not None:
                on_sample(mib, tree)
            stop.wait(every)

    t = threading.Thread(target=sample, daemon=True)
    t.start()
    _, err = proc.communicate()
    wall = time.perf_counter() - started
    stop.set()
    t.join()
    if proc.returncode:
        print(err[-2000:], file=sys.stderr)
    return wall, peak, proc.returncode


def bench_stage(landing: Path, work: Path, n_days: int, worker_counts: list[int]) -> None:
    """The telemetry stage alone over the first ``n_days`` of each vehicle, per worker count."""
    import logging
    import shutil

    from pipelines.ingest.stage import ingest_vehicle_days
    from pipelines.landing import days_with_data

    quiet = logging.getLogger("bench_stage")
    quiet.setLevel(logging.CRITICAL)
    found = days_with_data(landing, work / "probe", None)
    days = {v: d[:n_days] for v, d in found.items()}
    print(f"{'workers':>8}{'vehicle-days':>14}{'stage s':>10}{'s / day':>10}{'speed-up':>10}")
    first = None
    for w in worker_counts:
        home = work / f"stage_w{w}"
        shutil.rmtree(home, ignore_errors=True)
        os.environ["EV_ENERGY_INGEST_WORKERS"] = str(w)  # the index reads its worker count from settings
        t = time.perf_counter()
        res = ingest_vehicle_days(landing, home, days, None, quiet, workers=w)
        s = time.perf_counter() - t
        first = first or s
        print(
            f"{w:>8}{res.partitions:>14}{s:>10.1f}{s / res.partitions:>10.3f}{first / s:>9.2f}x", flush=True
        )


# One timing of the stage in a fresh process, run with the checkout under test on PYTHONPATH.
_STAGE_ONCE = """
import json, logging, sys, time
from datetime import date
from pathlib import Path
from pipelines.ingest.stage import ingest_vehicle_days
landing, home, days, workers = sys.argv[1], sys.argv[2], json.loads(sys.argv[3]), int(sys.argv[4])
days = {v: [date.fromisoformat(d) for d in ds] for v, ds in days.items()}
quiet = logging.getLogger("bench_stage")
quiet.setLevel(logging.CRITICAL)
t = time.perf_counter()
res = ingest_vehicle_days(Path(landing), Path(home), days, None, quiet, workers=workers)
print(json.dumps({"s": time.perf_counter() - t, "partitions": res.partitions}))
"""


def _stage_once(checkout: Path, landing: Path, home: Path, days: dict, workers: int) -> dict:
    """The telemetry stage of ``checkout``'s code over ``days`` in a fresh process (fresh ``home``)."""
    import json
    import shutil

    shutil.rmtree(home, ignore_errors=True)
    from bench.bench_daily import checkout_env

    env = {**checkout_env(checkout, home), "EV_ENERGY_INGEST_WORKERS": str(workers)}
    arg = json.dumps({v: [d.isoformat() for d in ds] for v, ds in days.items()})
    cmd = [sys.executable, "-P", "-c", _STAGE_ONCE, str(landing), str(home), arg, str(workers)]
    out = subprocess.run(cmd, env=env, cwd=checkout, capture_output=True, text=True)
    if out.returncode:
        sys.exit(f"the stage of {checkout} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_stage_against(
    landing: Path, work: Path, n_days: int, worker_counts: list[int], base: Path, repeat: int
) -> None:
    """The telemetry stage of this checkout and of ``base`` side by side, alternating, fresh processes."""
    import statistics

    from pipelines.landing import days_with_data

    found = days_with_data(landing, work / "probe", None)
    days = {v: d[:n_days] for v, d in found.items()}
    print(f"{'workers':>8}{'round':>7}{'vehicle-days':>14}{'this s':>9}{'base s':>9}{'base / this':>13}")
    for w in worker_counts:
        ours, theirs = [], []
        for k in range(repeat):
            pair = [("this", REPO), ("base", base)]
            for label, checkout in pair if k % 2 == 0 else pair[::-1]:  # who goes first alternates
                res = _stage_once(checkout, landing, work / f"stage_{label}_w{w}", days, w)
                (ours if label == "this" else theirs).append(res["s"])
            print(f"{w:>8}{k + 1:>7}{res['partitions']:>14}{ours[-1]:>9.1f}{theirs[-1]:>9.1f}"
                  f"{theirs[-1] / ours[-1]:>12.2f}x", flush=True)  # fmt: skip
        m_ours, m_base = statistics.median(ours), statistics.median(theirs)
        print(f"{w:>8}{'median':>7}{'':>14}{m_ours:>9.1f}{m_base:>9.1f}{m_base / m_ours:>12.2f}x", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--landing", type=Path, help="an existing landing zone (default: simulate one)")
    parser.add_argument("--start", type=date.fromisoformat, default=date(2013, 1, 1))
    parser.add_argument("--end", type=date.fromisoformat, default=date(2014, 12, 31))
    parser.add_argument(
        "--workers", type=int, nargs="+", default=[1, 2], help="ingest worker counts to compare"
    )
    parser.add_argument("--work", type=Path, help="folder for the HOMEs (default: a temporary one)")
    parser.add_argument("--stage-days", type=int, help="time the telemetry stage alone over this many days")
    parser.add_argument(
        "--base",
        type=Path,
        help="also run another checkout's code (e.g. a git archive of main), same landing; "
        "with --stage-days, its telemetry stage side by side",
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="with --stage-days and --base: alternating rounds"
    )
    args = parser.parse_args()

    sys.path.insert(0, str(REPO))
    from pipelines.landing import days_with_data

    work = args.work or Path(tempfile.mkdtemp(prefix="bench_backfill_"))
    landing = args.landing
    if landing is None or not landing.exists():
        from pipelines.simulate import simulate

        landing = landing or work / "landing"
        started = time.perf_counter()
        simulate(landing, work / "truth", start=args.start, end=args.end, progress=False)
        print(f"simulated {args.start}..{args.end} in {time.perf_counter() - started:.1f} s")

    if args.stage_days and args.base:
        bench_stage_against(landing, work, args.stage_days, args.workers, args.base.resolve(), args.repeat)
        return
    if args.stage_days:
        bench_stage(landing, work, args.stage_days, args.workers)
        return
    # The code of each column: this checkout's, and --base's, on PYTHONPATH (bench_daily's commands),
    # so a copy of this bench run with this virtualenv measures its own code, not the editable install's.
    from bench.bench_daily import checkout_env, checkout_run_command, step_times

    checkouts = [("this", REPO), *([("base", args.base.resolve())] if args.base else [])]
    rows: dict[str, list[str]] = {}
    columns = []
    for label, checkout in checkouts:
        for w in args.workers:
            home = work / f"home_{label}_w{w}"
            env = {**checkout_env(checkout, home), "EV_ENERGY_INGEST_WORKERS": str(w)}
            since = time.time()
            b_s, b_rss, b_rc = run_measured(checkout_run_command(landing, home), env)
            steps = step_times(home, since)
            last = max(max(days) for days in days_with_data(landing, home, None).values())
            daily = checkout_run_command(
                landing, home, "--start", (last - timedelta(days=1)).isoformat(), "--end", last.isoformat()
            )
            d_s, d_rss, d_rc = run_measured(daily, env)
            d2_s, _, _ = run_measured(daily, env)
            col = {
                "backfill wall (s)": f"{b_s:.1f}",
                **{f"  step {name} (s)": f"{sec:.1f}" for name, sec in steps.items()},
                "  outside the steps (s)": f"{b_s - sum(steps.values()):.1f}",
                "backfill peak RSS, process tree (MiB)": f"{b_rss:.0f}",
                "daily run, 2 vehicle-days + models (s)": f"{d_s:.1f}",
                "daily run again (s)": f"{d2_s:.1f}",
                "daily run peak RSS (MiB)": f"{d_rss:.0f}",
                "exit codes": f"{b_rc}/{d_rc}",
            }
            columns.append(f"{label} w={w}")
            for k, v in col.items():
                rows.setdefault(k, [""] * (len(columns) - 1)).append(v)
            for k in rows:  # a step another column had and this one did not
                rows[k] += [""] * (len(columns) - len(rows[k]))
            print(
                f"{label} workers={w}: " + ", ".join(f"{k.strip()} {v}" for k, v in col.items()), flush=True
            )

    print()
    print(f"{'measure':<44}" + "".join(f"{c:>14}" for c in columns))
    for k, vals in rows.items():
        print(f"{k:<44}" + "".join(f"{v:>14}" for v in vals))
    first = float(rows["backfill wall (s)"][0])
    print(f"{'backfill speed-up vs the first column':<44}" + "".join(
        f"{first / float(v):>13.2f}x" for v in rows["backfill wall (s)"]
    ))  # fmt: skip
    print(f"(landing {landing}; HOMEs in {work})")


if __name__ == "__main__":
    main()
