"""What a one-vehicle rerun costs in a large shard-day object, on local disk and on S3.

    .venv/bin/python bench/bench_shard_rewrite.py [--vehicles 25 125 625] [--rows 5600] [--repeat 3]

A shard-day object holds every vehicle of its shard on one day, and a rerun of one vehicle-day
replaces that vehicle's rows by rewriting the whole object (read, replace, one atomic write or PUT:
``pipelines.ingest.lake.write_shard_day``). For each object size (``--vehicles`` in the shard-day,
each with one simulated vehicle-day's rows cut to ``--rows``; 625 is a 10 000-car fleet on 16
shards), this writes the object once, then times replacing one vehicle's rows (median of
``--repeat``), on a local folder and on moto's S3 server (started here, as the cluster test does),
and prints the object's size, both times, their ratio and the bytes rewritten per vehicle-day.
Nothing is asserted: figures, not tests.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tests"))  # the S3 server the tests use

import pyarrow as pa  # noqa: E402
from services import s3_server, temp_root  # noqa: E402

from bench.bench_lake_layout import START, _as, _one_day  # noqa: E402
from pipelines.ingest.lake import vehicle_rows, write_shard_day  # noqa: E402
from pipelines.layout import LakeLayout  # noqa: E402
from pipelines.objectstore import ObjectPath  # noqa: E402

BUCKET = "ev-energy-bench"
SHARD = "s00"  # the object's name only: the bench writes the vehicles it is given into it


def _rewrite_s(lake: Path | ObjectPath, day: date, vehicle: str, rows: pa.Table, repeat: int) -> float:
    """Median seconds to replace ``vehicle``'s rows of the shard-day object (the others kept)."""
    times = []
    for k in range(repeat):
        new = rows.slice(0, len(rows) - 1 - k)  # other rows each time: a real replacement
        t0 = time.perf_counter()
        write_shard_day(lake, day, SHARD, {vehicle: new}, {vehicle: {"rerun": k}})
        times.append(time.perf_counter() - t0)
        assert len(vehicle_rows(LakeLayout(lake).shard_day(day, SHARD), vehicle)) == len(new)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", type=int, nargs="+", default=[25, 125, 625])
    ap.add_argument("--rows", type=int, default=5600, help="rows per vehicle-day (a real day: about 5 600)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(
        f"one vehicle-day replaced in a shard-day object, {args.rows} rows per vehicle, median of {args.repeat}"
    )
    print(f"{'vehicles':>9}{'object MB':>11}{'write all, local s':>20}{'rerun 1, local s':>18}"
          f"{'rerun 1, S3 s':>15}{'S3/local':>10}{'MB rewritten':>14}")  # fmt: skip
    with (
        tempfile.TemporaryDirectory(prefix="bench-rewrite-") as tmp,
        temp_root() as root,
        s3_server(root) as s3,
    ):
        s3.make_bucket(BUCKET)
        os.environ.update(s3.env())
        day_rows, report = _one_day(Path(tmp))
        day_rows = day_rows.slice(0, args.rows)
        for n in args.vehicles:
            vehicles = [f"car{i:05d}" for i in range(n)]
            tables = {v: _as(day_rows, v) for v in vehicles}
            local = Path(tmp) / f"local{n}"
            remote = ObjectPath(f"s3://{BUCKET}/lake{n}", endpoint=s3.endpoint)
            t0 = time.perf_counter()
            write_shard_day(local, START, SHARD, tables, dict.fromkeys(vehicles, report))
            write_all = time.perf_counter() - t0
            write_shard_day(remote, START, SHARD, tables, dict.fromkeys(vehicles, report))
            size_mb = LakeLayout(local).shard_day(START, SHARD).stat().st_size / 1e6
            who = vehicles[n // 2]
            local_s = _rewrite_s(local, START, who, tables[who], args.repeat)
            s3_s = _rewrite_s(remote, START, who, tables[who], args.repeat)
            print(f"{n:>9}{size_mb:>11.1f}{write_all:>20.2f}{local_s:>18.2f}{s3_s:>15.2f}"
                  f"{s3_s / local_s:>10.2f}{size_mb:>14.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
