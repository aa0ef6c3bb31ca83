"""Whether a HOME's written state is whole: every file a reader may open opens and is complete.

Used after a crash (``bench/crash_check.py``, ``tests/test_crash.py``): the published warehouse, every
lake Parquet file, the files under ``published/`` and the private state must each read to the end; a
file cut short by a kill is a corruption. Temporary files are not state (no reader opens them) and
are listed apart: the next run sweeps them (``pipelines.storage.clean_temporaries``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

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
            con.execute(f'SELECT * FROM "{table}"').fetch_arrow_table()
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
    layout = HomeLayout(Path(home))
    state = HomeState()
    if layout.warehouse.exists():
        state.files_checked += 1
        try:
            state.trips = _check_warehouse(layout.warehouse)
        except Exception as exc:  # any failure to read it is what this check reports
            state.corruptions[str(layout.warehouse)] = f"{type(exc).__name__}: {exc}"
    for tree in (layout.lake.root, layout.published_dir, layout.state_dir):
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
    for folder in (layout.root, layout.build_dir):
        if Path(folder).is_dir():
            state.temporaries += [str(e.path) for e in os.scandir(folder) if TEMP_NAME_RE.match(e.name)]
    return state
