"""Benchmark: what loading the Dagster definitions costs a fresh process, this checkout against another.

Every Dagster process of a deployment loads the code location before it does anything: each step of
a multiprocess run (the executor of scheduled and UI-launched runs), the run worker, the UI's code
server, the daemon's sensor and schedule ticks. This script starts fresh interpreters that import
``assets.definitions`` and build the repository, alternating this checkout's code and ``--base``'s
(``PYTHONPATH``, this virtualenv), and prints per checkout the median wall time, the peak RSS, and
which of the heavy libraries the load imported, side by side with the ratio.

    .venv/bin/python bench/bench_definitions_load.py --base /tmp/main_copy --repeat 7
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("scipy", "statsmodels", "matplotlib", "great_expectations", "sklearn")
LOAD = (
    "import sys, json, resource; from assets.definitions import defs; defs.get_repository_def(); "
    f"print(json.dumps([sorted(m for m in {HEAVY!r} if m in sys.modules), "
    "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss]))"
)


def load_once(checkout: Path) -> tuple[float, float, list[str]]:
    """Wall seconds, peak RSS (MiB) and the heavy libraries imported of one fresh process loading
    ``checkout``'s definitions."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    t = time.perf_counter()
    # -P: ``python -c`` would otherwise put the working directory before PYTHONPATH
    out = subprocess.run(
        [sys.executable, "-P", "-W", "ignore", "-c", LOAD],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    wall = time.perf_counter() - t
    heavy, maxrss_kib = json.loads(out.stdout.strip().splitlines()[-1])
    return wall, maxrss_kib / 1024, heavy


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--base", type=Path, help="another checkout (e.g. a git archive of main) side by side")
    ap.add_argument("--repeat", type=int, default=5, help="loads per checkout, alternating")
    args = ap.parse_args()
    checkouts = {"this checkout": REPO, **({"base": args.base.resolve()} if args.base else {})}
    walls: dict[str, list[float]] = {name: [] for name in checkouts}
    peaks: dict[str, float] = {name: 0.0 for name in checkouts}
    imported: dict[str, list[str]] = {}
    for _ in range(args.repeat):
        for name, checkout in checkouts.items():
            wall, peak, heavy = load_once(checkout)
            walls[name].append(wall)
            peaks[name] = max(peaks[name], peak)
            imported[name] = heavy
    result = {
        name: {
            "walls_s": [round(w, 3) for w in walls[name]],
            "median_s": round(statistics.median(walls[name]), 3),
            "peak_rss_mib": round(peaks[name], 1),
            "heavy_imported": imported[name],
        }
        for name in checkouts
    }
    print(json.dumps(result, indent=2))
    names = list(checkouts)
    print(f"{'loading the definitions, a fresh process':42}" + "".join(f"{n:>18}" for n in names))
    print(f"{'median wall (s)':42}" + "".join(f"{result[n]['median_s']:>18.2f}" for n in names))
    print(f"{'peak RSS (MiB)':42}" + "".join(f"{result[n]['peak_rss_mib']:>18.0f}" for n in names))
    print(
        f"{'heavy libraries imported':42}" + "".join(f"{len(result[n]['heavy_imported']):>18}" for n in names)
    )
    if args.base:
        ratio = result["base"]["median_s"] / result["this checkout"]["median_s"]
        print(f"{'wall, base / this':42}{ratio:>17.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
