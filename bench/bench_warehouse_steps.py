"""Benchmark: the trips and segments stages alone, this checkout against another, alternating.

Builds the warehouse of every vehicle-day of an existing HOME's lake (``--lake-home``, read only) into
fresh HOMEs under ``--work``, with what the ``trips`` then the ``segments`` asset run
(``pipelines.warehouse.stage``), in one process per build as ``ev-energy run`` does. With ``--base
DIR`` the other checkout's code (``PYTHONPATH=DIR``) builds too, alternating with this one
``--repeat`` times, so both see the same machine load; prints each build's seconds per stage and the
peak memory of its process tree (PSS), then the medians and their ratio. The builds' tables can be
compared with ``bench/compare_runs.py`` (each HOME is published).

    .venv/bin/python bench/bench_warehouse_steps.py --lake-home H --landing L --work W --base /tmp/main_copy
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bench_backfill import run_measured  # noqa: E402

# What runs in each build's process (the checkout's code on PYTHONPATH); prints the stages' seconds.
BUILD = r"""
import inspect, json, sys, time
from pathlib import Path
from pipelines import vehicles
from pipelines.ingest.lake import lake_vehicle_days
from pipelines.warehouse import Warehouse
from pipelines.warehouse.stage import build_segments_stage, build_trips_stage

def main():
    lake, landing, home, out = (Path(a) for a in sys.argv[1:5])
    days = lake_vehicle_days(lake)
    zones = vehicles.timezones(landing, days)
    wh = Warehouse(home)
    seconds = {}
    t = time.perf_counter()
    build_trips_stage(wh, lake, days, zones, **({"run_id": "bench"} if "run_id" in inspect.signature(build_trips_stage).parameters else {}))
    seconds["trips"] = time.perf_counter() - t
    t = time.perf_counter()
    if "timezones" in inspect.signature(build_segments_stage).parameters:
        build_segments_stage(wh, lake, days, zones, run_id="bench")
    else:
        build_segments_stage(wh, lake, days)
    seconds["segments"] = time.perf_counter() - t
    out.write_text(json.dumps(seconds))

if __name__ == "__main__":
    main()
"""


def build(checkout: Path, lake: Path, landing: Path, home: Path, work: Path) -> dict[str, float]:
    """One build of the warehouse by ``checkout``'s code: seconds per stage and the peak MiB."""
    shutil.rmtree(home, ignore_errors=True)
    home.mkdir(parents=True)
    script, out = work / "build.py", home / "seconds.json"
    script.write_text(BUILD)
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    # -P: the working directory must not come before PYTHONPATH (it may be a checkout).
    wall, peak, rc = run_measured(
        [sys.executable, "-P", str(script), str(lake), str(landing), str(home), str(out)], env, every=0.5
    )
    if rc:
        raise subprocess.CalledProcessError(rc, "build")
    return {**json.loads(out.read_text()), "wall": wall, "peak_mib": peak}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lake-home", type=Path, required=True, help="a HOME whose lake is built (read only)")
    ap.add_argument("--landing", type=Path, required=True, help="its landing zone (the vehicles' time zones)")
    ap.add_argument("--work", type=Path, required=True, help="folder for the builds' HOMEs")
    ap.add_argument("--base", type=Path, help="another checkout to build with, alternating")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    lake = args.lake_home.resolve() / "lake"
    checkouts = [("this", REPO), *([("base", args.base.resolve())] if args.base else [])]
    args.work.mkdir(parents=True, exist_ok=True)
    results: dict[str, list[dict]] = {name: [] for name, _ in checkouts}
    for i in range(args.repeat):
        for name, checkout in checkouts if i % 2 == 0 else checkouts[::-1]:
            r = build(checkout, lake, args.landing, args.work / f"{name}-{i}", args.work)
            results[name].append(r)
            print(
                f"{name} #{i}: trips {r['trips']:.1f} s, segments {r['segments']:.1f} s, "
                f"process {r['wall']:.1f} s, peak {r['peak_mib']:.0f} MiB",
                flush=True,
            )
    med = {
        n: {k: statistics.median(r[k] for r in rs) for k in ("trips", "segments", "peak_mib")}
        for n, rs in results.items()
    }
    for n, m in med.items():
        print(
            f"median {n}: trips {m['trips']:.1f} s, segments {m['segments']:.1f} s, "
            f"both {m['trips'] + m['segments']:.1f} s, peak {m['peak_mib']:.0f} MiB"
        )
    if args.base:
        t, b = med["this"], med["base"]
        print(
            f"this / base: trips {t['trips'] / b['trips']:.2f}, segments {t['segments'] / b['segments']:.2f}, "
            f"both {(t['trips'] + t['segments']) / (b['trips'] + b['segments']):.2f}, peak {t['peak_mib'] / b['peak_mib']:.2f}"
        )


if __name__ == "__main__":
    main()
