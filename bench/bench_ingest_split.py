"""Benchmark: where one candump -L log's ingest time goes, stage by stage, in one process.

Each stage is timed alone (wall and this thread's CPU seconds; the whole build counts every thread):

  inflate      ISA-L decompression of the file, output discarded (the floor)
  scan         the compiled kernel alone over the inflated pieces, in memory
  parse_chunk  the kernel, its wrapper and the regex lines (``candump.parse_chunk``)
  build        ``build_telemetry_day`` of every day of the file (inflate, scan, decode, 1 Hz)

    .venv/bin/python bench/bench_ingest_split.py --file /tmp/leafbench/leafbench_mixed/x.log.gz --repeat 3

The kernel is loaded and one build done before any timing (a worker that has built a day before).
Prints JSON: per stage the list of (wall s, CPU s) of each repeat, and the log's frames and text MiB.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from isal import isal_zlib

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.bench_ingest import bench_inflate  # noqa: E402
from pipelines.can.decode import load_signal_table  # noqa: E402
from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config  # noqa: E402
from pipelines.ingest.formats import candump, candump_scan  # noqa: E402
from pipelines.ingest.formats.textio import iter_line_views  # noqa: E402


def thread_cpu_s() -> float:
    """CPU seconds of the calling thread (user + system)."""
    r = resource.getrusage(resource.RUSAGE_THREAD)
    return r.ru_utime + r.ru_stime


def process_cpu_s() -> float:
    """CPU seconds of the whole process, every thread."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def timed(fn: Callable[[], object], cpu: Callable[[], float] = thread_cpu_s) -> tuple[float, float]:
    """(wall s, CPU s) of one call."""
    c, t = cpu(), time.perf_counter()
    fn()
    return round(time.perf_counter() - t, 3), round(cpu() - c, 3)


def split(path: Path, repeat: int) -> dict:
    """Every stage of one log, ``repeat`` times each, stages alternating."""
    candump_scan.load()
    pieces = [bytes(p) for p, _ in iter_line_views(path)]
    bufs = [np.frombuffer(p, np.uint8) for p in pieces]
    wanted = np.array(sorted(load_signal_table()), np.uint32)
    lut = candump_scan.wanted_lut(wanted)
    stats = candump.ReadStats()
    with tempfile.TemporaryDirectory() as tmp:
        vd = Path(tmp) / "bench"
        vd.mkdir()
        (vd / path.name).symlink_to(path.resolve())
        cfg = read_vehicle_config(vd)
        index = vd.parent / "index.json"
        days = discover_days(vd, cfg, index)
        build_telemetry_day(vd, cfg, days[0], index)  # warm
        stages: dict[str, Callable[[], object]] = {
            "inflate": lambda: bench_inflate(path, isal_zlib),
            "scan": lambda: [candump_scan.scan(b, lut) for b in bufs],
            "parse_chunk": lambda: [candump.parse_chunk(p, 1, stats, wanted) for p in pieces],
        }
        out: dict[str, list[tuple[float, float]]] = {k: [] for k in [*stages, "build"]}
        for _ in range(repeat):
            for name, fn in stages.items():
                out[name].append(timed(fn))
            out["build"].append(
                timed(lambda: [build_telemetry_day(vd, cfg, d, index) for d in days], process_cpu_s)
            )
    return {
        "file": str(path),
        "frames": stats.frames // max(repeat, 1),  # one parse_chunk pass per repeat, counted in one stats
        "text_mib": round(sum(map(len, pieces)) / 2**20, 1),
        **out,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--file", type=Path, required=True, help="a candump -L log, plain or gzip")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    res = split(args.file, args.repeat)
    print("{\n" + ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in res.items()) + "\n}")


if __name__ == "__main__":
    main()
