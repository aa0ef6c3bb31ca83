"""Fault injection: SIGKILL `ev-energy run` at random moments; nothing published breaks, reruns are identical.

    .venv/bin/python bench/crash_check.py                   # 100 kills on 3 simulated days
    .venv/bin/python bench/crash_check.py --kills 20 --seed 1 --work /tmp/crash
    .venv/bin/python bench/crash_check.py --rerun-every 3    # two of three kills hit a recovering run

Simulates a small landing (``pipelines.simulate``), runs the pipeline once cleanly (the reference) and
once more in the home under test (so it has a published state to lose). Then, ``--kills`` times: starts
``ev-energy run`` on that home, kills its process group with SIGKILL at a random moment of the run
(spread over the time the last rerun took from its log's first line to its end, a tenth of them
earlier, during start-up), and records where the kill landed (the step of the run log's last line; ``write``
when a temporary file was present, i.e. mid-write). After each kill it checks that every file a reader
may open (the published warehouse, every lake Parquet file, ``published/``, the private state) reads to
the end (``pipelines.integrity.check_home``), then runs to the end again and compares all the output
tables with the clean run's, value for value (``pipelines.integrity.compare_homes``, as bench/compare_runs.py, rtol 0), and checks that no
temporary file is left. With ``--rerun-every K`` only every K-th kill is followed by a run to the end;
the runs between are killed again while they recover from the kill before (the integrity check still
follows every kill), which costs a third of the time at K = 3 and tests recovery from repeated crashes.
Prints one line per kill and a summary table; exits 1 on any corruption, any
rerun that differs or fails, or any leftover temporary file.
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter
from datetime import date, timedelta
from pathlib import Path

from pipelines.integrity import check_home, compare_homes
from pipelines.layout import HomeLayout
from pipelines.simulate import simulate

EV_ENERGY = Path(sys.executable).with_name("ev-energy")
# A run-log line: "<date> <time> <LEVEL> <run id 8> <step key> <EVENT>: ..."
LOG_LINE_RE = re.compile(r"^\S+ \S+ +\S+ +[0-9a-f]{8} (?P<step>\S+) (?P<event>\w+):")
STAGE_OF_STEP = {
    "telemetry_1hz": "ingest",
    "trips": "sql (trips)",
    "segments": "sql (segments)",
    "report": "publish (report)",
}


def run_cmd(landing: Path, home: Path) -> list[str]:
    """The command line of one run."""
    return [str(EV_ENERGY), "run", "--landing", str(landing), "--home", str(home)]


def run_env() -> dict[str, str]:
    """The run's environment: its instance under HOME, a start date before the simulated days."""
    env = {k: v for k, v in os.environ.items() if k != "DAGSTER_HOME"}
    env["EV_ENERGY_START_DATE"] = "2013-01-01"
    return env


def run_to_end(landing: Path, home: Path) -> tuple[int, float]:
    """Run the pipeline to the end; its exit status and wall time."""
    started = time.perf_counter()
    proc = subprocess.run(run_cmd(landing, home), env=run_env(), capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-3000:] + proc.stderr[-3000:])
    return proc.returncode, time.perf_counter() - started


def newest_log(home: Path) -> Path | None:
    """The run log written last, if any."""
    logs = sorted(HomeLayout(home).logs_dir.glob("run-*.log"), key=lambda p: p.stat().st_mtime_ns)
    return logs[-1] if logs else None


def log_span_s(log: Path | None) -> float:
    """Seconds from a run log's first stamped line to its last (the run's work after start-up)."""
    stamps = re.findall(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d) ", log.read_text() if log else "", re.M)
    if len(stamps) < 2:
        return 1.0
    first, last = (time.mktime(time.strptime(s, "%Y-%m-%d %H:%M:%S")) for s in (stamps[0], stamps[-1]))
    return max(1.0, last - first + 1.0)


def landed_in(home: Path, log: Path | None, mid_write: bool) -> str:
    """Where a kill landed: the stage of the run log's last step line, and whether a write was in flight."""
    stage = "start-up"
    if log is not None:
        stage = "start-up (log open)"
        for line in log.read_text(errors="replace").splitlines():
            match = LOG_LINE_RE.match(line)
            if match and match["step"] != "-":
                step = match["step"]
                stage = STAGE_OF_STEP.get(step, "fits (models)")
            elif line.startswith(" ") or line.startswith("Run "):
                stage = "end (summary)"
    return f"{stage}, mid-write" if mid_write else stage


def kill_once(landing: Path, home: Path, delay_s: float, after_log: bool) -> str:
    """Start a run, SIGKILL its process group after ``delay_s`` (counted from its log's creation when
    ``after_log``); returns where it landed ("finished" when the run ended first)."""
    before = newest_log(home)
    proc = subprocess.Popen(
        run_cmd(landing, home),
        env=run_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    if after_log:
        while proc.poll() is None and newest_log(home) in (before, None):
            time.sleep(0.05)
    deadline = time.monotonic() + delay_s
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    if proc.poll() is not None:
        return "finished before the kill"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    log = newest_log(home)
    mid_write = bool(check_home(home).temporaries)
    return landed_in(home, log if log != before else None, mid_write)


def main() -> int:
    """Run the harness; print one line per kill and the summary."""
    warnings.filterwarnings("ignore")  # pandas' deprecation notes from DuckDB's .df() in compare()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=100, help="how many runs to kill (default 100)")
    ap.add_argument("--days", type=int, default=3, help="simulated days (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill moments and the simulation")
    ap.add_argument("--work", type=Path, help="working folder (default: a new temporary folder)")
    ap.add_argument(
        "--rerun-every",
        type=int,
        default=1,
        help="run to the end and compare after every K-th kill (default 1); the runs between are killed "
        "again mid-recovery, every kill still followed by the integrity check",
    )
    args = ap.parse_args()

    work = args.work or Path(tempfile.mkdtemp(prefix="crash_check_"))
    landing, clean, home = work / "landing", work / "clean", work / "home"
    if not landing.exists():
        first = date(2013, 6, 3)
        simulate(
            landing,
            work / "truth",
            start=first,
            end=first + timedelta(days=args.days - 1),
            seed=args.seed,
            progress=False,
        )
    code, clean_s = run_to_end(landing, clean)
    if code != 0:
        raise SystemExit(f"the clean run failed ({code})")
    work_s = log_span_s(newest_log(clean))
    code, _ = run_to_end(landing, home)
    if code != 0:
        raise SystemExit(f"the first run of the home under test failed ({code})")
    startup_s = max(1.0, clean_s - work_s)
    print(f"work {work}; clean run {clean_s:.1f} s, {work_s:.1f} s of it after the log opened")

    rng = random.Random(args.seed)
    landed: Counter[str] = Counter()
    corruptions, differing, failed_reruns, leftovers, rerun_s = 0, 0, 0, 0, []
    for i in range(args.kills):
        early = rng.random() < 0.1
        delay = rng.uniform(0, startup_s) if early else rng.uniform(0, work_s * 1.05)
        where = kill_once(landing, home, delay, after_log=not early)
        landed[where] += 1
        state = check_home(home)
        corruptions += len(state.corruptions)
        if (i + 1) % args.rerun_every and i + 1 < args.kills:
            print(
                f"kill {i + 1:>3}: {delay:5.1f} s after {'start' if early else 'log opened'}  {where:<32} "
                f"files {state.files_checked:>3} whole {'yes' if state.whole else 'NO'}  "
                f"temporaries {len(state.temporaries)}  (next run killed too)",
                flush=True,
            )
            for path, why in state.corruptions.items():
                print(f"    corrupt: {path}: {why}")
            continue
        code, seconds = run_to_end(landing, home)
        rerun_s.append(seconds)
        # A rerun reuses the file index and the unchanged fits, so it is quicker than the clean run, and
        # a loaded machine slows both parts: the next kill moments are drawn over what the reruns take.
        work_s = log_span_s(newest_log(home))
        startup_s = max(1.0, seconds - work_s)
        after = check_home(home)
        corruptions += len(after.corruptions)
        leftovers += len(after.temporaries)
        diff = compare_homes(clean, home) if code == 0 else {}
        identical = code == 0 and all(d == 0 for _, _, d in diff.values())
        failed_reruns += code != 0
        differing += code == 0 and not identical
        problems = [*state.corruptions.items(), *after.corruptions.items()]
        print(
            f"kill {i + 1:>3}: {delay:5.1f} s after {'start' if early else 'log opened'}  {where:<32} "
            f"files {state.files_checked:>3} whole {'yes' if state.whole else 'NO'}  "
            f"temporaries {len(state.temporaries)} -> {len(after.temporaries)}  "
            f"rerun {'exit ' + str(code) if code else 'identical' if identical else 'DIFFERS'}",
            flush=True,
        )
        for path, why in problems:
            print(f"    corrupt: {path}: {why}")
        if not identical and diff:
            print("    " + ", ".join(f"{t}: {d} rows differ" for t, (_, _, d) in diff.items() if d))

    print()
    print(f"{'kills tried':<40}{args.kills:>8}")
    for where, n in sorted(landed.items()):
        print(f"  {'landed in ' + where:<38}{n:>8}")
    print(f"{'corrupt files after a kill (want 0)':<40}{corruptions:>8}")
    reruns = len(rerun_s)
    print(f"{'reruns identical to the clean run':<40}{reruns - differing - failed_reruns:>8} of {reruns}")
    print(f"{'reruns that failed (want 0)':<40}{failed_reruns:>8}")
    print(f"{'temporary files left after rerun (want 0)':<40}{leftovers:>8}")
    if rerun_s:
        print(f"{'rerun wall time, median (s)':<40}{sorted(rerun_s)[len(rerun_s) // 2]:>8.1f}")
    return 1 if corruptions or differing or failed_reruns or leftovers else 0


if __name__ == "__main__":
    sys.exit(main())
