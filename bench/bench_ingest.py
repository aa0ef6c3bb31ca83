"""Benchmark: read-decode-resample of a full-rate Leaf vehicle-day (candump -L, gzip).

Prints side by side, from one run:
  ours        build_telemetry_day (inflate + compiled scan + decode + streamed 1 Hz resample + derive)
  reference   python-can's LogReader + cantools decode_message per frame (on the first N frames)
  inflate     decompressing the same file only: ISA-L (what ours uses) and zlib
and the ratios, plus the peak memory (max RSS) of ours in a fresh child process.

    .venv/bin/python bench/bench_ingest.py --hours 2
    .venv/bin/python bench/bench_ingest.py --hours 24 --data-dir /tmp/leafbench24   # keeps the file
    .venv/bin/python bench/bench_ingest.py --generator mixed --hours 2   # the variant: bench/leafgen_mixed.py
    .venv/bin/python bench/bench_ingest.py --file /path/to/any.log.gz     # any candump -L log
    .venv/bin/python bench/bench_ingest.py --generator mixed --base /tmp/main_copy   # + main's code

``--base DIR`` also times another checkout's ``build_telemetry_day`` on the same file in the same run
(a fresh process with ``PYTHONPATH=DIR``, kernel loaded first, as ours): ``base_s``, ``speedup_vs_base``.

``ours_s`` is one warm run (the compiled scan kernel already loaded in the process, as in a worker
that has ingested a day before); ``kernel_load_s`` is what loading it costs a fresh process once.
``reference_s`` is python-can + cantools extrapolated from its first ``--reference-frames`` frames.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import zlib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from isal import igzip, isal_zlib

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench.leafgen_mixed import write_log, write_stamps  # noqa: E402
from pipelines.can.crc import crc8_rows  # noqa: E402

# (id, frames per second): a ZE0 EV-CAN at about 760 frames/s
SCHEDULE = [(0x1DB, 100), (0x1DC, 100), (0x1DA, 100), (0x1D4, 100), (0x11A, 100), (0x284, 50), (0x176, 50),
            (0x55B, 10), (0x54C, 10), (0x54F, 10), (0x5C5, 10), (0x50C, 10), (0x59E, 10), (0x5BC, 2),
            (0x180, 98)]  # fmt: skip
HEX = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)


def make_day(path: Path, hours: float, t0: float) -> int:
    """Write a gzip candump -L file of ``hours`` of driving at full bus rate; returns frames written."""
    seconds = int(hours * 3600)
    rng = np.random.default_rng(0)
    # ISA-L level 2 compresses about as well as gzip -3 at several times the speed: a 24 h day
    # (65 M frames, 3 GB of text) is generated in a couple of minutes instead of ten
    with igzip.open(path, "wb", compresslevel=2) as out:
        for block in range(0, seconds, 600):  # 10-minute blocks bound memory
            n_s = min(600, seconds - block)
            ids, ts = [], []
            for fid, rate in SCHEDULE:
                k = np.arange(n_s * rate)
                ts.append(t0 + block + k / rate + (fid % 97) * 1e-5)
                ids.append(np.full(len(k), fid, dtype=np.uint32))
            t = np.concatenate(ts)
            cid = np.concatenate(ids)
            order = np.argsort(t, kind="stable")
            t, cid = t[order], cid[order]
            n = len(t)
            data = rng.integers(0, 256, size=(n, 8), dtype=np.uint8)
            m = cid == 0x1DB
            cur = (rng.normal(-60, 40, m.sum()) * 2).astype(np.int64) & 0x7FF  # raw, + = into pack
            volt = np.full(m.sum(), 760, dtype=np.int64)  # 380 V
            data[m, 0] = cur >> 3
            data[m, 1] = (cur & 7) << 5
            data[m, 2] = volt >> 2
            data[m, 3] = (volt & 3) << 6
            data[m, 6] = np.arange(m.sum()) % 4
            crc_ids = np.isin(cid, [0x1DB, 0x1DC, 0x55B, 0x1DA, 0x1D4, 0x50C])
            data[crc_ids, 7] = crc8_rows(data[crc_ids], 7)
            # fixed-width lines: "(SSSSSSSSSS.UUUUUU) can0 III#" + 16 hex + "\n" = 46 bytes
            line = np.zeros((n, 46), dtype=np.uint8)
            write_stamps(line, np.round(t * 1e6).astype(np.int64))
            line[:, 18:25] = np.frombuffer(b") can0 ", dtype=np.uint8)
            for j in range(3):
                line[:, 27 - j] = HEX[(cid >> (4 * j)) & 0xF]
            line[:, 28] = ord("#")
            line[:, 29:45:2] = HEX[data >> 4]
            line[:, 30:46:2] = HEX[data & 0xF]
            line[:, 45] = 10
            out.write(line.tobytes())
    return seconds * sum(r for _, r in SCHEDULE)


def bench_inflate(path: Path, module) -> float:
    """Seconds to decompress the file with ``module`` (zlib or isal_zlib), output discarded."""
    t = time.perf_counter()
    dec = module.decompressobj(wbits=47)
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            dec.decompress(chunk)
    return time.perf_counter() - t


def load_kernel() -> float:
    """Seconds a fresh process spends loading (or, the first time on a machine, compiling) the scan;
    0 for a checkout without it (the same bench run against older code)."""
    try:
        from pipelines.ingest.formats import candump_scan
    except ImportError:
        return 0.0

    t = time.perf_counter()
    if hasattr(candump_scan, "load"):  # the signature the reads use
        candump_scan.load()
    else:
        candump_scan.scan(np.frombuffer(b"(1.1) a 1#\n", np.uint8), candump_scan.wanted_lut(None))
    return time.perf_counter() - t


def bench_ours(vehicle_dir: Path, days=None) -> tuple[float, int, dict, list]:
    """Seconds to build every day of ``days`` (default: every day the folder's logs touch)."""
    from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config

    cfg = read_vehicle_config(vehicle_dir)
    index = vehicle_dir.parent / "index.json"
    found = discover_days(vehicle_dir, cfg, index)  # the pipeline's sensor builds the file index beforehand
    rows, reports, issues = 0, [], []
    c, t = cpu_s(), time.perf_counter()
    for day in days or found:
        r = build_telemetry_day(vehicle_dir, cfg, day, index)
        rows += r.table.num_rows
        reports.append(r.report)
        issues += [str(i) for i in r.issues]
    bench_ours.cpu_s = cpu_s() - c  # type: ignore[attr-defined]
    return time.perf_counter() - t, rows, reports, issues


def cpu_s() -> float:
    """CPU seconds of this process so far, every thread (user + system): on a loaded machine the
    wall time follows the other jobs, the CPU time much less."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def bench_reference(path: Path, limit: int) -> tuple[float, int]:
    import can
    import cantools

    db = cantools.database.load_file(str(REPO / "pipelines" / "can" / "leaf.dbc"))
    known = {m.frame_id for m in db.messages}
    c, t = cpu_s(), time.perf_counter()
    n = 0
    for msg in can.LogReader(str(path)):
        if msg.arbitration_id in known and not msg.is_fd and len(msg.data) == 8:
            db.decode_message(msg.arbitration_id, msg.data)
        n += 1
        if n >= limit:
            break
    bench_reference.cpu_s = cpu_s() - c  # type: ignore[attr-defined]
    return time.perf_counter() - t, n


BASE_CHILD = """
import sys, time, json, resource
from pathlib import Path
import numpy as np
try:
    from pipelines.ingest.formats import candump_scan
    candump_scan.scan(np.frombuffer(b"(1.1) a 1#\\n", np.uint8), candump_scan.wanted_lut(None))
except ImportError:
    pass
from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config
vd = Path(sys.argv[1]); cfg = read_vehicle_config(vd); ix = vd.parent / "index.json"
days = discover_days(vd, cfg, ix)
cpu = lambda: sum(resource.getrusage(resource.RUSAGE_SELF)[:2])
c, t = cpu(), time.perf_counter()
for d in days:
    build_telemetry_day(vd, cfg, d, ix)
print(json.dumps({"s": time.perf_counter() - t, "cpu_s": cpu() - c}))
"""


def bench_base(vehicle_dir: Path, base: Path) -> dict:
    """Seconds (wall ``s``, CPU ``cpu_s``) another checkout (``base``) takes to build every day of the
    folder (kernel loaded)."""
    env = {**os.environ, "PYTHONPATH": str(base)}
    out = subprocess.run(
        [sys.executable, "-c", BASE_CHILD, str(vehicle_dir)],
        env=env,
        cwd=base,
        capture_output=True,
        text=True,
    )
    if out.returncode:
        sys.exit(f"the base checkout failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def child_peak_rss(vehicle_dir: Path) -> float:
    """Max RSS (MiB) of a fresh process that builds every day of the folder once."""
    code = (
        f"import sys, resource; sys.path.insert(0, {str(REPO)!r});"
        "from pathlib import Path;"
        "from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config;"
        f"vd = Path({str(vehicle_dir)!r}); cfg = read_vehicle_config(vd); ix = vd.parent / 'index.json';"
        "[build_telemetry_day(vd, cfg, d, ix) for d in discover_days(vd, cfg, ix)];"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def measure(vd: Path, path: Path, reference_frames: int, memory: bool, base: Path | None = None) -> dict:
    """Every figure of one log, side by side: ours (warm), the reference, inflate alone, peak RSS."""
    t_load = load_kernel()
    t_isal = bench_inflate(path, isal_zlib)
    t_zlib = bench_inflate(path, zlib)
    t_ours, rows, reports, issues = bench_ours(vd)
    ours_cpu = bench_ours.cpu_s  # type: ignore[attr-defined]
    base_run = bench_base(vd, base) if base else None
    n = reports[0]["frames_read"] if reports else 0  # the first day reads the whole file
    t_ref, n_ref = bench_reference(path, reference_frames)
    ref_s = t_ref / max(n_ref, 1) * n
    ref_cpu = bench_reference.cpu_s / max(n_ref, 1) * n  # type: ignore[attr-defined]
    res = {
        "file": str(path),
        "days": len(reports),
        "frames": n,
        "rows_1hz": rows,
        "ours_s": t_ours,
        "reference_s": ref_s,
        "reference_measured": {"frames": n_ref, "s": t_ref},
        "inflate_s": t_isal,
        "inflate_zlib_s": t_zlib,
        "kernel_load_s": t_load,
        "ours_fps": n / t_ours,
        "reference_fps": n_ref / t_ref,
        "inflate_fps": n / t_isal,
        "speedup_vs_reference": ref_s / t_ours,
        "slowdown_vs_inflate": t_ours / t_isal,
        "fraction_of_inflate_floor": t_isal / t_ours,
        "ours_cpu_s": ours_cpu,
        "reference_cpu_s": ref_cpu,
        "speedup_vs_reference_cpu": ref_cpu / ours_cpu,
        **(
            {
                "base": str(base),
                "base_s": base_run["s"],
                "base_cpu_s": base_run["cpu_s"],
                "speedup_vs_base": base_run["s"] / t_ours,
                "speedup_vs_base_cpu": base_run["cpu_s"] / ours_cpu,
            }
            if base_run
            else {}
        ),
        "frames_dropped": sum(sum(r["frames_dropped"].values()) for r in reports),
        "issues": issues[:5],
    }
    if memory:
        res["peak_rss_mib"] = child_peak_rss(vd)
    return res


def print_table(res: dict) -> None:
    """The figures of :func:`measure` as a small table."""
    print(f"\n{'path':<26}{'M frames/s':>12}{'ours is':>14}")
    rows = (
        ("ours", "ours (whole path)", res["ours_s"]),
        ("reference", "python-can + cantools", res["reference_s"]),
        ("inflate", "inflate only (ISA-L)", res["inflate_s"]),
        ("inflate_zlib", "inflate only (zlib)", res["inflate_zlib_s"]),
    )
    for k, label, secs in rows:
        ratio = secs / res["ours_s"]
        rel = "-" if k == "ours" else (f"{ratio:.1f}x faster" if ratio >= 1 else f"{1 / ratio:.2f}x slower")
        print(f"{label:<26}{res['frames'] / secs / 1e6:>12.2f}{rel:>14}")
    print(f"CPU s (every thread): ours {res['ours_cpu_s']:.2f}, reference {res['reference_cpu_s']:.1f} "
          f"({res['speedup_vs_reference_cpu']:.1f}x)"
          + (f", base {res['base_cpu_s']:.2f} ({res['speedup_vs_base_cpu']:.2f}x)" if "base_cpu_s" in res else ""))  # fmt: skip
    if "base_s" in res:
        print(f"{'base checkout':<26}{res['frames'] / res['base_s'] / 1e6:>12.2f}"
              f"{res['speedup_vs_base']:>12.2f}x faster")  # fmt: skip
    if "peak_rss_mib" in res:
        print(f"peak RSS of ours (fresh process): {res['peak_rss_mib']:.0f} MiB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=2.0, help="hours of full-rate driving in the day (max 24)")
    ap.add_argument(
        "--reference-frames", type=int, default=300_000, help="frames for the per-frame reference"
    )
    ap.add_argument("--data-dir", type=Path, help="keep (and reuse) the generated day here")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--file", type=Path, help="measure this candump -L log (plain or gzip) instead")
    ap.add_argument(
        "--base", type=Path, help="also time this checkout (e.g. a copy of main) on the same file"
    )
    ap.add_argument(
        "--generator",
        choices=("uniform", "mixed"),
        default="uniform",
        help="uniform: this script's one-width log; mixed: bench/leafgen_mixed.py (interfaces, ids, widths)",
    )
    args = ap.parse_args()
    if args.file:
        with tempfile.TemporaryDirectory() as tmp:
            vd = Path(tmp) / "bench"
            vd.mkdir()
            (vd / args.file.name).symlink_to(args.file.resolve())
            res = measure(vd, args.file, args.reference_frames, not args.no_memory, args.base)
        print(json.dumps(res, indent=2))
        print_table(res)
        return
    if not 0 < args.hours <= 24:
        ap.error("--hours must be in (0, 24]")
    # 00:00 local (Europe/Brussels, CEST) so that a 24 h day stays inside one local day
    t0 = datetime(2013, 6, 3, 22, 0, tzinfo=UTC).timestamp()
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data_dir or Path(tmp)
        vd = root / f"leafbench_{args.generator}"
        vd.mkdir(parents=True, exist_ok=True)
        path = vd / "leafbench_2013-06-04.log.gz"
        stamp = vd.parent / f"hours_{args.generator}.txt"
        if not (path.exists() and stamp.exists() and stamp.read_text() == str(args.hours)):
            g = time.perf_counter()
            if args.generator == "mixed":
                write_log(path, args.hours, t0)
            else:
                make_day(path, args.hours, t0)
            stamp.write_text(str(args.hours))
            (vd.parent / "index.json").unlink(missing_ok=True)
            print(f"generated in {time.perf_counter() - g:.0f} s", flush=True)
        print(f"{path.stat().st_size / 2**20:.0f} MiB gzip ({args.generator}, {args.hours:g} h)", flush=True)
        res = {"generator": args.generator, "hours": args.hours}
        res |= measure(vd, path, args.reference_frames, not args.no_memory, args.base)
        print(json.dumps(res, indent=2))
        print_table(res)


if __name__ == "__main__":
    main()
