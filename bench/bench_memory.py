"""Benchmark: peak memory and time of each stage of one ``ev-energy run``, from its process tree.

Runs ``ev-energy run`` on a landing zone into a HOME and samples, every ``--every`` seconds, the
memory of the whole process tree (PSS summed: the pages a forkserver shares with its workers count
once, see ``bench_backfill.run_measured``). Each sample is put under the step running at that
moment, read from the run's own log (``HOME/logs/run-*.log``: every ``STEP_START`` names its step);
what comes before the first step (imports, definitions, the landing index) is ``(before the runs)``.
Prints per step: seconds, peak and mean memory, and the whole run's peak. Target (issue 16): every
stage <= 1 GiB.

    .venv/bin/python bench/bench_memory.py --landing /tmp/sim/landing --home /tmp/mem_home
    .venv/bin/python bench/bench_memory.py --landing L --home H -- --start 2014-12-30 --end 2014-12-31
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--landing", type=Path, required=True)
    ap.add_argument("--home", type=Path, required=True, help="the run's HOME (kept; reused if built)")
    ap.add_argument("--every", type=float, default=0.2, help="seconds between samples")
    ap.add_argument("rest", nargs="*", help="more arguments for ev-energy run (after --)")
    args = ap.parse_args()

    env = {**os.environ, "DAGSTER_HOME": str(args.home / ".dagster")}
    cmd = [str(EV_ENERGY), "run", "--landing", str(args.landing), "--home", str(args.home), *args.rest]
    follower = StepFollower(args.home / "logs", time.time() - 1)
    stats: dict[str, list[float]] = {}  # step -> [first seen s, last seen s, peak MiB, sum MiB, samples]
    order: list[str] = []
    started = time.perf_counter()

    def sample(mib: float) -> None:
        step = follower.current() if (args.home / "logs").exists() else BEFORE
        now = time.perf_counter() - started
        if step not in stats:
            stats[step] = [now, now, 0.0, 0.0, 0]
            order.append(step)
        s = stats[step]
        s[1], s[2], s[3], s[4] = now, max(s[2], mib), s[3] + mib, s[4] + 1

    wall, peak, rc = run_measured(cmd, env, every=args.every, on_sample=sample)
    print(f"{'step':<44}{'from s':>8}{'for s':>8}{'peak MiB':>10}{'mean MiB':>10}")
    for step in order:
        first, last, top, total, n = stats[step]
        print(f"{step:<44}{first:>8.1f}{last - first:>8.1f}{top:>10.0f}{total / n:>10.0f}")
    print(f"whole run: {wall:.1f} s, peak {peak:.0f} MiB (process tree, PSS), exit {rc}")


if __name__ == "__main__":
    main()
