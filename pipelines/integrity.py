"""Whether a HOME's written state is whole: every file a reader may open opens and is complete.

Also: :func:`compare_homes`, the outputs of two runs compared value for value (bench/compare_runs.py).

Used after a crash (``bench/crash_check.py``, ``tests/test_crash.py``): the published warehouse, every
lake Parquet file, the files under ``published/`` and the private state must each read to the end; a
file cut short by a kill is a corruption. Temporary files are not state (no reader opens them) and
are listed apart: the next run sweeps them (``pipelines.storage.clean_temporaries``).
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import duckdb
import pandas as pd
import pyarrow.parquet as pq

from pipelines.layout import HomeLayout
from pipelines.storage import TEMP_NAME_RE

# The warehouse tables a published copy must hold (views such as `telemetry` read the lake).
WAREHOUSE_TABLES = ("trips", "segments", "warehouse_info")


@dataclass
class HomeState:
    """What :func:`check_home` found: files read whole, corruptions (path: why), temporaries left."""

    files_checked: int = 0
    corruptions: dict[str, str] = field(default_factory=dict)
    temporaries: list[str] = field(default_factory=list)
    trips: int | None = None

    @property
    def whole(self) -> bool:
        """No file a reader may open is corrupt."""
        return not self.corruptions


def _check_warehouse(path: Path) -> int:
    con = duckdb.connect(str(path), read_only=True)
    try:
        tables = {r[0] for r in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
        missing = [t for t in WAREHOUSE_TABLES if t not in tables]
        if missing:
            raise ValueError(f"tables missing: {', '.join(missing)}")
        for table in sorted(tables):
            # Reading every column of every row touches every block of the file.
            con.execute(f'SELECT * FROM "{table}"').fetchall()
        return con.execute("SELECT count(*) FROM trips").fetchone()[0]
    finally:
        con.close()


def _check_file(path: Path) -> None:
    suffix = path.suffix.lower()
    if suffix == ".parquet":
        pq.read_table(path)
    elif suffix == ".csv":
        frame = pd.read_csv(path)
        text = path.read_bytes()
        if text and not text.endswith(b"\n"):
            raise ValueError(f"the last line is cut ({len(frame)} rows read)")
    elif suffix == ".json":
        json.loads(path.read_text())
    elif suffix == ".html":
        if not path.read_text().rstrip().endswith("</html>"):
            raise ValueError("no closing </html>")
    elif suffix == ".md" and path.stat().st_size == 0:
        raise ValueError("empty")


def check_home(home: Path) -> HomeState:
    """Open and read to the end every file a reader of ``home`` may open; list corruptions and temporaries."""
    layout = HomeLayout(home)
    state = HomeState()
    if layout.warehouse.exists():
        state.files_checked += 1
        try:
            state.trips = _check_warehouse(layout.warehouse)
        except Exception as exc:  # any failure to read it is what this check reports
            state.corruptions[str(layout.warehouse)] = f"{type(exc).__name__}: {exc}"
    # An object-store lake has no temporary objects to find (a write is one PUT), and reading it back
    # whole is the integration test's business, not this local crash check's.
    trees = [t for t in (layout.lake.root, layout.published_dir, layout.state_dir) if isinstance(t, Path)]
    for tree in trees:
        for dirpath, _dirs, files in os.walk(tree):
            for name in sorted(files):
                path = Path(dirpath) / name
                if TEMP_NAME_RE.match(name):
                    state.temporaries.append(str(path))
                    continue
                state.files_checked += 1
                try:
                    _check_file(path)
                except Exception as exc:  # as above: reported, not raised
                    state.corruptions[str(path)] = f"{type(exc).__name__}: {exc}"
    for folder in (layout.local_root, layout.build_dir):
        if Path(folder).is_dir():
            state.temporaries += [str(e.path) for e in os.scandir(folder) if TEMP_NAME_RE.match(e.name)]
    return state


# The output tables two runs over the same landing must give alike (bench/compare_runs.py).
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


def compare_homes(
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
