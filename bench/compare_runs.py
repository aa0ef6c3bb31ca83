"""Compare the outputs of two runs of the pipeline, table by table, value by value.

    .venv/bin/python bench/compare_runs.py HOME_A HOME_B [--rtol 1e-9] [--table trips ...] [--common-columns]

Opens both published warehouses read-only and compares every output table (trips, segments, screening,
fits, coefficients, predictions, accuracy), leaving out the columns that name a run or a time of writing
(``run_id``, ``*_at``). Rows are matched on their key columns (text, integers, dates), in order.

- ``--rtol 0`` (the default): every value must be equal to the bit.
- ``--rtol R``: floating-point values (also those inside JSON columns) may differ by a relative R (and an
  absolute R for values near zero). DuckDB sums a group's doubles in whatever order its threads finish,
  so two runs of the same SQL on the same lake can differ in the last bit; ``fingerprint`` columns hash
  those bits, so they are left out too.

Prints one line per table and exits 1 when any table differs.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

import duckdb
import pandas as pd

from pipelines.layout import HomeLayout

TABLES = ("trips", "segments", "screening", "fits", "coefficients", "predictions", "accuracy")


def _volatile(column: str, rtol: float) -> bool:
    return column == "run_id" or column.endswith("_at") or (rtol > 0 and column == "fingerprint")


def _close(a: Any, b: Any, rtol: float) -> bool:
    """Equal, or numbers within ``rtol``; JSON text is compared as the structure it holds."""
    if isinstance(a, str) and isinstance(b, str) and a[:1] in "[{" and a != b:
        try:
            return _close(json.loads(a), json.loads(b), rtol)
        except ValueError:
            return False
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rtol) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y, rtol) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return math.isclose(a, b, rel_tol=rtol, abs_tol=rtol)
    if a is None or b is None or a is pd.NA or b is pd.NA:
        return (a is None or a is pd.NA) and (b is None or b is pd.NA)
    return a == b


def _frame(con: duckdb.DuckDBPyConnection, db: str, table: str, rtol: float) -> pd.DataFrame:
    frame = con.execute(f"SELECT * FROM {db}.{table}").df()
    return _resorted(frame[[c for c in frame.columns if not _volatile(c, rtol)]])


def _resorted(frame: pd.DataFrame) -> pd.DataFrame:
    keys = [c for c in frame.columns if not pd.api.types.is_float_dtype(frame[c]) and not c.endswith("_json")]
    return frame.sort_values(keys, na_position="first", kind="stable").reset_index(drop=True)


def compare(
    home_a: Path, home_b: Path, tables: tuple[str, ...] = TABLES, rtol: float = 0.0, common: bool = False
) -> dict:
    """Per table: (rows in A, rows in B, rows that differ). ``common``: compare the columns both have (a
    run that added a column against one without it); the others are named on stderr."""
    con = duckdb.connect()
    con.execute("ATTACH $p AS a (READ_ONLY)", {"p": str(HomeLayout(home_a).warehouse)})
    con.execute("ATTACH $p AS b (READ_ONLY)", {"p": str(HomeLayout(home_b).warehouse)})
    out = {}
    for table in tables:
        a, b = _frame(con, "a", table, rtol), _frame(con, "b", table, rtol)
        if common and list(a.columns) != list(b.columns):
            only = sorted(set(a.columns) ^ set(b.columns))
            print(
                f"{table}: compared without the columns only one run has: {', '.join(only)}", file=sys.stderr
            )
            shared = [c for c in a.columns if c in set(b.columns)]
            a, b = _resorted(a[shared]), _resorted(b[shared])
        if list(a.columns) != list(b.columns):
            raise SystemExit(f"{table}: the two warehouses have different columns")
        if len(a) != len(b):
            out[table] = (len(a), len(b), abs(len(a) - len(b)))
            continue
        rows_a = a.astype(object).where(a.notna(), None).itertuples(index=False)
        rows_b = b.astype(object).where(b.notna(), None).itertuples(index=False)
        differ = sum(not _close(list(x), list(y), rtol) for x, y in zip(rows_a, rows_b, strict=True))
        out[table] = (len(a), len(b), differ)
    return out


def main() -> int:
    warnings.filterwarnings("ignore", module="duckdb")  # pandas' deprecation notes from DuckDB's .df()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("home_a", type=Path)
    ap.add_argument("home_b", type=Path)
    ap.add_argument("--rtol", type=float, default=0.0, help="relative tolerance of floats (default 0: bits)")
    ap.add_argument("--table", action="append", choices=TABLES, help="only these tables (repeatable)")
    ap.add_argument("--common-columns", action="store_true", help="compare only the columns both runs have")
    args = ap.parse_args()
    result = compare(args.home_a, args.home_b, tuple(args.table or TABLES), args.rtol, args.common_columns)
    for table, (n_a, n_b, differ) in result.items():
        verdict = "identical" if differ == 0 else f"{differ} rows differ"
        print(f"{table:<13} {n_a:>8} rows | {n_b:>8} rows | {verdict} (rtol {args.rtol:g})")
    return 0 if all(d == 0 for _, _, d in result.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
