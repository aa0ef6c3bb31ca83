"""Benchmark: peak memory and time of each stage of one ``ev-energy run``, from its process tree.

Runs ``ev-energy run`` on a landing zone into a HOME and samples, every ``--every`` seconds, the
memory of the whole process tree (PSS summed: the pages a forkserver shares with its workers count
once, see ``bench_backfill.run_measured``). Each sample is put under the step running at that
moment, read from the run's own log (``HOME/logs/run-*.log``: every ``STEP_START`` names its step);
what comes before the first step (imports, definitions, the landing index) is ``(before the runs)``.
Prints per step: when it was first seen and for how long (sampled), its seconds as the run's log
times them (summed over the Dagster runs: a fleet's run has one per shard), peak and mean memory,
and the whole run's peak. Target (issue 16): every stage <= 1 GiB. ``--by-process`` also prints, for
each step, the processes at its peak sample: the run's own, the fork server, its workers, others.

    .venv/bin/python bench/bench_memory.py --landing /tmp/sim/landing --home /tmp/mem_home
    .venv/bin/python bench/bench_memory.py --landing L --home H -- --start 2014-12-30 --end 2014-12-31
    .venv/bin/python bench/bench_memory.py --landing L --home H --base /tmp/main_copy   # H-base, then H

``--base DIR`` first runs another checkout's code (``PYTHONPATH=DIR``, as ``bench_daily.py --base``)
into ``H-base``, then this checkout into ``H``, and prints both and their ratios per step.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bench_backfill import EV_ENERGY, run_measured  # noqa: E402
from bench.bench_daily import checkout_env, checkout_run_command, step_times  # noqa: E402

BEFORE = "(before the runs)"


class StepFollower:
    """The step a run is in, from the newest run log under ``logs`` that appeared after ``since``."""

    def __init__(self, logs: Path, since: float) -> None:
        self.logs, self.since = logs, since
        self.path: Path | None = None
        self.offset = 0
        self.step = BEFORE

    def current(self) -> str:
        if self.path is None:
            fresh = [p for p in self.logs.glob("run-*.log") if p.stat().st_mtime >= self.since]
            if not fresh:
                return self.step
            self.path = max(fresh, key=lambda p: p.stat().st_mtime)
        with open(self.path, encoding="utf-8", errors="replace") as fh:
            fh.seek(self.offset)
            text = fh.read()
        cut = text.rfind("\n") + 1  # a line being written is read next time, whole
        self.offset += len(text[:cut].encode("utf-8"))
        for line in text[:cut].splitlines():
            parts = line.split()
            if len(parts) > 5 and parts[5] == "STEP_START:":
                self.step = parts[4]
            elif len(parts) > 5 and parts[5] in ("STEP_SUCCESS:", "STEP_FAILURE:"):
                self.step = f"(after {parts[4]})"
        return self.step


def roles(tree: dict[int, tuple[int, int]], root: int) -> list[tuple[str, float]]:
    """The processes of one sample as (role, PSS MiB), biggest first: ``run`` is the command itself, a
    process running multiprocessing's fork server is ``forkserver`` and its children ``worker``."""

    def cmdline(pid: int) -> str:
        try:
            return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            return "?"

    servers = {pid for pid in tree if pid != root and "forkserver" in cmdline(pid)}
    out = []
    for pid, (parent, kib) in tree.items():
        if pid == root:
            role = "run"
        elif parent in servers:
            role = "worker"
        elif pid in servers:
            role = "forkserver"
        else:
            role = " ".join(Path(a).name for a in cmdline(pid).split()[:2]) or "?"
        out.append((role, kib / 1024))
    return sorted(out, key=lambda r: -r[1])


def measure(cmd: list[str], env: dict[str, str], home: Path, every: float) -> dict:
    """One measured ``ev-energy run``: per step [first seen s, last seen s, peak MiB, sum MiB, samples],
    in the order the steps came, the wall time, the peak, the exit code, and per step its seconds as the
    run's log times them, summed over the Dagster runs (a fleet's run is one per shard)."""
    follower = StepFollower(home / "logs", time.time() - 1)
    stats: dict[str, list[float]] = {}
    order: list[str] = []
    started = time.perf_counter()

    tops: dict[str, list[tuple[str, float]]] = {}

    def sample(mib: float, tree: dict[int, tuple[int, int]]) -> None:
        step = follower.current() if (home / "logs").exists() else BEFORE
        now = time.perf_counter() - started
        if step not in stats:
            stats[step] = [now, now, 0.0, 0.0, 0]
            order.append(step)
        s = stats[step]
        if mib > s[2]:
            root = next(pid for pid, (parent, _) in tree.items() if parent == 0)
            tops[step] = roles(tree, root)
        s[1], s[2], s[3], s[4] = now, max(s[2], mib), s[3] + mib, s[4] + 1

    since = time.time()
    wall, peak, rc = run_measured(cmd, env, every=every, on_sample=sample)
    return {
        "stats": stats,
        "order": order,
        "wall": wall,
        "peak": peak,
        "rc": rc,
        "log": step_times(home, since),
        "tops": tops,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--landing", type=Path, required=True)
    ap.add_argument("--home", type=Path, required=True, help="the run's HOME (kept; reused if built)")
    ap.add_argument("--every", type=float, default=0.2, help="seconds between samples")
    ap.add_argument(
        "--base",
        type=Path,
        help="first run another checkout's code (PYTHONPATH=DIR, this virtualenv) into HOME-base, then this one",
    )
    ap.add_argument("--by-process", action="store_true", help="print each step's peak per process")
    ap.add_argument("rest", nargs="*", help="more arguments for ev-energy run (after --)")
    args = ap.parse_args()

    runs = []
    if args.base:
        home = args.home.with_name(args.home.name + "-base")
        cmd = checkout_run_command(args.landing, home, *args.rest)
        runs.append(("base", measure(cmd, checkout_env(args.base.resolve(), home), home, args.every)))
    env = {**os.environ, "DAGSTER_HOME": str(args.home / ".dagster")}
    cmd = [str(EV_ENERGY), "run", "--landing", str(args.landing), "--home", str(args.home), *args.rest]
    runs.append(("this", measure(cmd, env, args.home, args.every)))
    for name, run in runs:
        print(f"== {name}")
        print(f"{'step':<44}{'from s':>8}{'for s':>8}{'log s':>8}{'peak MiB':>10}{'mean MiB':>10}")
        for step in run["order"]:
            first, last, top, total, n = run["stats"][step]
            logged = run["log"].get(step, float("nan"))
            print(f"{step:<44}{first:>8.1f}{last - first:>8.1f}{logged:>8.1f}{top:>10.0f}{total / n:>10.0f}")
        print(
            f"whole run: {run['wall']:.1f} s, peak {run['peak']:.0f} MiB (process tree, PSS), exit {run['rc']}"
        )
        if args.by_process:
            print("at each step's peak, per process (PSS MiB):")
            for step in run["order"]:
                parts = ", ".join(f"{role} {mib:.0f}" for role, mib in run["tops"].get(step, []) if mib >= 1)
                print(f"  {step}: {parts}")
    if len(runs) == 2:
        (_, base), (_, this) = runs
        print(f"== this / base ({args.base})")
        print(f"{'step (log s)':<44}{'base s':>8}{'this s':>8}{'ratio':>7}{'base MiB':>10}{'this MiB':>10}")
        for step in [
            s for s in this["order"] if s in base["stats"] and s in base["log"] and s in this["log"]
        ]:
            b, t = base["log"][step], this["log"][step]
            ratio = t / b if b else float("nan")
            top_b, top_t = base["stats"][step][2], this["stats"][step][2]
            print(f"{step:<44}{b:>8.1f}{t:>8.1f}{ratio:>7.2f}{top_b:>10.0f}{top_t:>10.0f}")
        print(
            f"{'whole run':<44}{base['wall']:>8.1f}{this['wall']:>8.1f}{this['wall'] / base['wall']:>7.2f}"
            f"{base['peak']:>10.0f}{this['peak']:>10.0f}"
        )


if __name__ == "__main__":
    main()
