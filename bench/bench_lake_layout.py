"""Files in the lake and what a reader of one vehicle pays: shard-day objects against one file per
vehicle-day (the layout before issue 17), side by side on the same rows.

    .venv/bin/python bench/bench_lake_layout.py [--vehicles 200] [--days 5] [--rows 5600]

Builds N vehicles × D days of telemetry (one simulated vehicle-day's rows, relabelled per vehicle and
cut to ``--rows``, about a real day's 5 600), writes them in both layouts into a temporary folder:

- old: ``telemetry_1hz/vehicle=V/date=D/part-0.parquet`` + ``ingest_reports/vehicle=V/date=D/report.json``
  (temporary file, fsync, rename for each, as the old ``write_partition`` did);
- new: one telemetry stage's :class:`pipelines.ingest.lake.ShardDayWriter` (staging, then one object
  per shard-day, atomic);

and prints the files and bytes of each, the time to write each, and the time DuckDB takes to read one
vehicle's days (``read_parquet(files) WHERE vehicle_id = ?``, as ``telemetry_steps.sql`` does) in each.
Timings are ratios measured in the same run; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from datetime import date, timedelta
from pathlib import Path

os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config
from pipelines.ingest.lake import ShardDayWriter
from pipelines.layout import LakeLayout
from pipelines.shards import shard_count
from pipelines.simulate import simulate
from pipelines.storage import atomic_path, atomic_write_text

START = date(2013, 3, 4)


def _one_day(root: Path) -> tuple[pa.Table, dict]:
    simulate(root / "landing", root / "truth", vehicles=1, start=START, end=START, seed=3, progress=False)
    vdir = next(p for p in (root / "landing").iterdir() if p.is_dir())
    cfg = read_vehicle_config(vdir)
    built = build_telemetry_day(vdir, cfg, discover_days(vdir, cfg)[0])
    return built.table, built.report


def _as(table: pa.Table, vehicle_id: str) -> pa.Table:
    i = table.schema.get_field_index("vehicle_id")
    return table.set_column(i, table.schema.field(i), pa.array([vehicle_id] * len(table), pa.string()))


def _tree(root: Path) -> tuple[int, int]:
    files = [p for p in root.rglob("*") if p.is_file()]
    return len(files), sum(p.stat().st_size for p in files)


def _read_s(files: list[str], vehicle_id: str, repeat: int = 5) -> tuple[float, int]:
    con = duckdb.connect()
    con.execute("SET threads = 1")  # as the warehouse sums trips: one thread, comparable
    sql = "SELECT count(*), sum(speed_kmh) FROM read_parquet($f) WHERE vehicle_id = $v"
    times, rows = [], 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        rows = con.execute(sql, {"f": files, "v": vehicle_id}).fetchone()[0]
        times.append(time.perf_counter() - t0)
    con.close()
    return statistics.median(times), rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", type=int, default=200)
    ap.add_argument("--days", type=int, default=5)
    ap.add_argument("--rows", type=int, default=5600, help="rows per vehicle-day (a real day: about 5 600)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-lake-") as tmp:
        root = Path(tmp)
        day_rows, report = _one_day(root)
        day_rows = day_rows.slice(0, args.rows)
        vehicles = [f"car{i:05d}" for i in range(args.vehicles)]
        days = [START + timedelta(days=k) for k in range(args.days)]
        tables = {v: _as(day_rows, v) for v in vehicles}

        old, new = root / "old", root / "new"
        t0 = time.perf_counter()
        for v in vehicles:
            for d in days:
                folder = f"vehicle={v}/date={d.isoformat()}"
                part = old / "telemetry_1hz" / folder / "part-0.parquet"
                with atomic_path(part) as tmp:
                    pq.write_table(tables[v], tmp, compression="zstd")
                rep = old / "ingest_reports" / folder / "report.json"
                atomic_write_text(rep, json.dumps(report, indent=2, sort_keys=True, default=str))
        old_write = time.perf_counter() - t0

        t0 = time.perf_counter()
        writer = ShardDayWriter(new, root / "staging")
        for v in vehicles:  # the stage's order: vehicle by vehicle, each one's days
            for d in days:
                writer.add(v, d, tables[v], report)
        writer.flush()
        new_write = time.perf_counter() - t0

        (old_files, old_bytes), (new_files, new_bytes) = _tree(old), _tree(new)
        who = vehicles[len(vehicles) // 2]
        old_read, old_rows = _read_s(
            [str(old / "telemetry_1hz" / f"vehicle={who}" / f"date={d}" / "part-0.parquet") for d in days],
            who,
        )
        lake = LakeLayout(new)
        new_read, new_rows = _read_s([str(lake.partition(who, d)) for d in days], who)
        assert old_rows == new_rows == args.rows * args.days
    print(
        f"{args.vehicles} vehicles x {args.days} days, {args.rows} rows per vehicle-day, "
        f"EV_ENERGY_SHARDS={shard_count()}"
    )
    print(f"{'':<34}{'one file per vehicle-day':>26}{'one object per shard-day':>26}{'new/old':>9}")
    print(f"{'files (telemetry + reports)':<34}{old_files:>26d}{new_files:>26d}{new_files / old_files:>9.3f}")
    print(f"{'bytes':<34}{old_bytes:>26d}{new_bytes:>26d}{new_bytes / old_bytes:>9.3f}")
    print(f"{'write all (s)':<34}{old_write:>26.2f}{new_write:>26.2f}{new_write / old_write:>9.2f}")
    print(
        f"{'read 1 vehicle, all its days (s)':<34}{old_read:>26.4f}{new_read:>26.4f}{new_read / old_read:>9.2f}"
    )


if __name__ == "__main__":
    main()
