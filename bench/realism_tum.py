"""Compare the simulator with the real TUM BMW i3 trips: prints the figures side by side, writes a PNG.

.venv/bin/python bench/realism_tum.py [--tum /work/shared/data/tum_i3] [--out realism_tum.png]
"""

from __future__ import annotations

import argparse
import time
from datetime import date
from pathlib import Path

from pipelines.simulate.realism import figure, sim_sample, summary, tum_sample


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--tum", type=Path, default=Path("/work/shared/data/tum_i3"))
    ap.add_argument("--out", type=Path, default=Path("realism_tum.png"))
    ap.add_argument("--year", type=int, default=2013)
    args = ap.parse_args()
    t0 = time.perf_counter()
    real = tum_sample(args.tum)
    sim = sim_sample(date(args.year, 1, 1), date(args.year, 12, 31))
    a, b = summary(real), summary(sim)
    print(f"{'figure':34s} {real.name:>14s} {sim.name:>16s}")
    for k in a:
        print(f"{k:34s} {a[k]:14.2f} {b[k]:16.2f}")
    figure(real, sim, args.out)
    print(f"figure written to {args.out} ({time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
