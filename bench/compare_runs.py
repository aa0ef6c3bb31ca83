"""Compare the outputs of two runs of the pipeline, table by table, value by value.

    .venv/bin/python bench/compare_runs.py HOME_A HOME_B [--rtol 1e-9] [--table trips ...] [--common-columns]

Opens both published warehouses read-only and compares every output table (trips, segments, screening,
fits, coefficients, predictions, accuracy), leaving out the columns that name a run or a time of writing
(``run_id``, ``*_at``). Rows are matched on their key columns (text, integers, dates), in order.

- ``--rtol 0`` (the default): every value must be equal to the bit.
- ``--rtol R``: floating-point values (also those inside JSON columns) may differ by a relative R (and an
  absolute R for values near zero), to compare runs of different code; ``fingerprint`` columns hash
  the bits, so they are left out too. Two runs of the same code over the same landing are identical
  to the bit (the trips' and segments' sums run on one DuckDB thread, ``single_threaded``).

Prints one line per table and exits 1 when any table differs.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from pipelines.integrity import TABLES, compare_homes


def main() -> int:
    warnings.filterwarnings("ignore", module="duckdb")  # pandas' deprecation notes from DuckDB's .df()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("home_a", type=Path)
    ap.add_argument("home_b", type=Path)
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance of floats (default 0: bits)")
    ap.add_argument("--table", action="append", choices=TABLES, help="only these tables (repeatable)")
    ap.add_argument("--common-columns", action="store_true", help="compare only the columns both runs have")
    args = ap.parse_args()
    result = compare_homes(
        args.home_a, args.home_b, tuple(args.table or TABLES), args.rtol, args.common_columns
    )
    for table, (n_a, n_b, differ) in result.items():
        verdict = "identical" if differ == 0 else f"{differ} rows differ"
        print(f"{table:<13} {n_a:>8} rows | {n_b:>8} rows | {verdict} (rtol {args.rtol:g})")
    return 0 if all(d == 0 for _, _, d in result.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
