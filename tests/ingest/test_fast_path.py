"""The fast path (compiled scan + streamed aggregation) against the simple path (regex per line, the
whole day in memory) on logs with every defect the rules handle. No timing here: see the bench."""

from __future__ import annotations

import gzip
from datetime import UTC, date, datetime
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from polars.testing import assert_frame_equal

from pipelines.can.crc import crc8
from pipelines.ingest import build_telemetry_day, canstream, read_vehicle_config
from pipelines.ingest.discover import build_index
from pipelines.ingest.formats import textio
from pipelines.ingest.formats.candump import ReadStats, parse_chunk

from .leafgen import candump_lines, make_drive, write_text

DAY = date(2013, 3, 5)
T0 = datetime(2013, 3, 5, 8, 0, tzinfo=UTC).timestamp()
WANTED = np.array([0x1DB, 0x1DC, 0x284, 0x54C, 0x55B, 0x5BC], dtype=np.uint32)


def _shift(line: str, dt: float) -> str:
    ts, rest = line[1:].split(")", 1)
    return f"({float(ts) + dt:.6f}){rest}"


def _nasty_lines(seed: int = 7) -> list[str]:
    """A 25 Hz drive (the stuck-counter rule applies) with every defect sprinkled in."""
    rng = np.random.default_rng(seed)
    lines = candump_lines(make_drive(T0, 240, seed=seed), rate_hz=25)
    bat = [k for k, ln in enumerate(lines) if " 1DB#" in ln]
    for k in bat[5::97]:  # bad CRC
        lines[k] = lines[k][:-2] + ("00" if not lines[k].endswith("00") else "01")
    for a, b in zip(bat[40::131], bat[41::131], strict=False):  # stuck counter: payload repeated
        lines[b] = lines[b].split("#")[0] + "#" + lines[a].split("#")[1]
    for k in bat[60::173]:  # voltage sentinel 0x3FF, CRC sealed again
        head, data = lines[k].split("#")
        b = bytearray(bytes.fromhex(data))
        b[2], b[3] = 0xFF, b[3] | 0xC0
        b[7] = crc8(bytes(b[:7]))
        lines[k] = f"{head}#{b.hex().upper()}"
    for k in rng.choice(len(lines), 25, replace=False):  # corrupt lines of several kinds
        kind = int(rng.integers(4))
        lines[k] = ["garbage here", lines[k][:20], lines[k].replace("(", "[", 1), lines[k][:-3] + "ZZZ"][kind]
    for k in range(300, 320):  # jitter within the 1 s tolerance: out of order, kept and sorted
        lines[k] = _shift(lines[k], -0.4)
    for k in range(2000, 2030):  # clock jumps back an hour: dropped until it catches up
        lines[k] = _shift(lines[k], -3600)
    lines[1000:1000] = lines[990:1000]  # duplicated run of frames
    lines[1500:1500] = [lines[1495]]  # a duplicate with other frames between the copies
    lines[2500:2500] = [lines[2500].replace("can0", "can1").replace("#", "#", 1)]  # other interface
    lines[2600:2600] = ["(1362470500.000000) can0 1DB#R", "(1362470500.000000) can0 1DB##1AABB"]  # RTR, FD
    lines[3000:3000] = [_shift(ln, 0.000001).replace(" 55B#", " 0000055B#") for ln in lines[3000:3040]]
    return lines


@pytest.fixture
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Tiny chunks and blocks: seconds, duplicates and jitter straddle many borders."""
    monkeypatch.setattr(textio, "CHUNK_BYTES", 4096)
    monkeypatch.setattr(canstream, "BLOCK_FRAMES", 700)


def _both(vd: Path) -> None:
    cfg = read_vehicle_config(vd)
    fast = build_telemetry_day(vd, cfg, DAY)
    slow = build_telemetry_day(vd, cfg, DAY, engine="simple")
    a, b = pl.from_arrow(fast.table), pl.from_arrow(slow.table)
    assert a.height > 100
    assert_frame_equal(a, b, check_exact=False, rel_tol=1e-12, abs_tol=1e-12)
    assert fast.table.schema.metadata == slow.table.schema.metadata
    assert fast.report == slow.report
    assert [(i.file, i.line, i.severity, i.message) for i in fast.issues] == [
        (i.file, i.line, i.severity, i.message) for i in slow.issues
    ]
    return fast.report


def test_fast_and_simple_paths_agree_on_a_nasty_log(tmp_path: Path, small_blocks: None) -> None:
    vd = tmp_path / "leaf01"
    lines = _nasty_lines()
    raw = gzip.compress(("\n".join(lines) + "\n").encode())
    vd.mkdir()
    (vd / "leaf01_2013-03-05.log.gz").write_bytes(raw)
    # a second file repeating part of the same seconds (overlap rule), plain text with CRLF ends
    (vd / "leaf01_b.log").write_bytes(("\r\n".join(lines[4000:4600]) + "\r\n").encode())
    report = _both(vd)
    dropped = report["frames_dropped"]
    for reason in (
        "bad_crc",
        "stuck_counter",
        "corrupt_line",
        "duplicate",
        "out_of_order",
        "sentinel",
        "overlap",
    ):
        assert dropped[reason] > 0, reason


def test_fast_and_simple_paths_agree_on_a_truncated_gzip(tmp_path: Path, small_blocks: None) -> None:
    vd = tmp_path / "leaf01"
    raw = gzip.compress(("\n".join(_nasty_lines(3)) + "\n").encode())
    write_text(vd / "x.txt", [])  # not a log: refused the same way by both
    (vd / "cut.log.gz").write_bytes(raw[: len(raw) * 2 // 3])
    _both(vd)


def test_files_interleaving_in_time_fall_back_to_the_whole_day(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipelines.ingest import build_can

    calls: list[str] = []
    simple = build_can._can_seconds_simple

    def spy(*args, **kwargs):
        calls.append("simple")
        return simple(*args, **kwargs)

    monkeypatch.setattr(build_can, "_can_seconds_simple", spy)
    vd = tmp_path / "leaf01"
    lines = candump_lines(make_drive(T0, 300, seed=1), rate_hz=10)
    write_text(vd / "a.log", lines[len(lines) // 2 :])
    write_text(vd / "b.log", lines[: len(lines) // 2])
    cfg = read_vehicle_config(vd)
    entries = build_index(vd, cfg)
    assert _both(vd)["frames_dropped"]["overlap"] == 0 and calls == ["simple"]  # in time order: streamed
    calls.clear()
    # an index that orders b.log (earlier in time) after a.log: the stream cannot merge them
    for e in entries:
        if e.name == "b.log":
            e.start_us = max(x.start_us for x in entries) + 1
    fast = build_telemetry_day(vd, cfg, DAY, entries=entries)
    assert calls == ["simple"]
    slow = build_telemetry_day(vd, cfg, DAY, entries=entries, engine="simple")
    assert_frame_equal(pl.from_arrow(fast.table), pl.from_arrow(slow.table))
    assert fast.report == slow.report and fast.table.num_rows == 300


def test_swar_parse_matches_regex_per_line() -> None:
    lines = _nasty_lines(11)[:3000]
    lines += [
        "(1362470400.5) can0 1DB#0011",  # short fraction, short payload
        "(1362470400.1234567) vcan12 18DAF110#0102030405060708",  # long fraction, extended id
        "(1362470400.000001) can0 1db#aabbccddeeff0011",  # lower case hex
        "(1362470400.000001) can0 1DB#",  # no payload
        "  (1362470400.000001)  can0  1DB#00  ",  # extra blanks: regex only
    ] * 40
    chunk = ("\n".join(lines) + "\n").encode()
    for wanted in (None, WANTED):
        s1, s2 = ReadStats(), ReadStats()
        a = parse_chunk(chunk, 1, s1, wanted, fast=True)
        b = parse_chunk(chunk, 1, s2, wanted, fast=False)
        for col in ("ts_us", "can_id", "dlc", "data", "line"):
            np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
        fields = ("lines", "frames", "corrupt", "skipped", "corrupt_lines", "id_counts")
        assert [getattr(s1, f) for f in fields] == [getattr(s2, f) for f in fields]
    # one width throughout (the quick path), and the same chunk with one line broken in two
    same = [ln for ln in _nasty_lines(5) if len(ln) == 45][:500]
    for text in (
        "\n".join(same) + "\n",
        "\n".join([*same[:100], same[100][:20], same[100][20:], *same[101:]]) + "\n",
    ):
        s1, s2 = ReadStats(), ReadStats()
        a = parse_chunk(text.encode(), 1, s1, WANTED, fast=True)
        b = parse_chunk(text.encode(), 1, s2, WANTED, fast=False)
        np.testing.assert_array_equal(a.ts_us, b.ts_us)
        np.testing.assert_array_equal(a.data, b.data)
        assert (s1.lines, s1.frames, s1.corrupt_lines) == (s2.lines, s2.frames, s2.corrupt_lines)


def _same_parse(chunk: bytes | memoryview, wanted) -> None:
    s1, s2 = ReadStats(), ReadStats()
    a = parse_chunk(chunk, 1, s1, wanted, fast=True)
    b = parse_chunk(bytes(chunk), 1, s2, wanted, fast=False)
    for col in ("ts_us", "can_id", "dlc", "data", "line"):
        np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
    fields = ("lines", "frames", "corrupt", "skipped", "corrupt_lines", "fd", "fd_lines", "id_counts")
    assert [getattr(s1, f) for f in fields] == [getattr(s2, f) for f in fields]


def test_scan_counts_many_extended_ids_and_blank_chunks_like_the_regex() -> None:
    # 700 distinct 29-bit ids: more than the kernel's id table holds, the rest are listed per frame
    ext = [f"(1362470400.{k:06d}) can1 {0x18DA0000 + k * 7:08X}#01020304" for k in range(2100)]
    ext = [ext[k % 700] if k % 3 else ext[k] for k in range(2100)]
    wanted = np.array([0x1DB, 0x18DA0000 + 7 * 5, 0x18DA0000 + 7 * 650], dtype=np.uint32)
    chunk = ("\n".join(ext) + "\n").encode()
    for w in (None, wanted):
        _same_parse(chunk, w)
        _same_parse(memoryview(chunk)[: chunk.rindex(b"\n", 0, len(chunk) - 1) + 1], w)  # a view
    # mostly blank lines: more than the kernel's list of lines left to the regex, read by regex
    blanks = ("\n" * 5000 + "(1362470400.000001) can0 1DB#00112233\n" + "\n\r\n" * 3000).encode()
    for w in (None, WANTED):
        _same_parse(blanks, w)
    s = ReadStats()
    assert len(parse_chunk(blanks, 1, s, WANTED)) == 1 and s.lines == 11001 and s.skipped == 11000


@pytest.mark.parametrize("gz", [False, True])
def test_line_views_give_the_text_chunks_text(tmp_path: Path, gz: bool) -> None:
    rng = np.random.default_rng(3)
    widths = rng.integers(0, 300, 4000)
    widths[1000:1003] = 9000  # lines longer than a piece: the cut line spans several pieces
    text = b"".join(b"x" * int(w) + b"\n" for w in widths) + b"no newline at the end"
    path = tmp_path / ("t.log.gz" if gz else "t.log")
    path.write_bytes(gzip.compress(text) if gz else text)
    for size in (4096, 1 << 16):
        views = list(textio.iter_line_views(path, chunk_bytes=size, threaded=True))
        chunks = list(textio.iter_text_chunks(path, chunk_bytes=size))
        assert b"".join(bytes(v) for v, _ in views) == b"".join(c for c, _ in chunks) == text + b"\n"
        assert all(bytes(v).endswith(b"\n") for v, _ in views) and not any(t for _, t in views)
    if gz:  # a cut stream: the same text before it, then the flag
        path.write_bytes(gzip.compress(text)[:-5000])
        views = list(textio.iter_line_views(path, chunk_bytes=4096))
        chunks = list(textio.iter_text_chunks(path, chunk_bytes=4096))
        assert views[-1] == (b"", True) and chunks[-1] == (b"", True)
        assert b"".join(bytes(v) for v, _ in views[:-1]) == b"".join(c for c, _ in chunks[:-1])


def test_a_reader_stopped_early_leaves_no_thread_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The fast path inflates in a helper thread: a consumer that stops after the first chunk (a day
    that needs the whole-day path) must stop it, not leave it blocked on a full queue."""
    import threading

    from pipelines.ingest.formats import candump

    monkeypatch.setattr(textio, "VIEW_CHUNK_BYTES", 1 << 14)  # many pieces, each a few queue slots

    lines = candump_lines(make_drive(T0, 600, seed=2), rate_hz=25)
    path = tmp_path / "d.log.gz"
    path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))
    stats = ReadStats()
    frames = candump.iter_candump(path, stats, WANTED)
    first = next(frames)
    assert len(first) > 0
    frames.close()
    assert not [t for t in threading.enumerate() if t.name == "textio-inflate"]
    whole = candump.ReadStats()
    assert sum(len(f) for f in candump.iter_candump(path, whole, WANTED)) > len(first)
    assert whole.lines == len(lines) and not [t for t in threading.enumerate() if t.name == "textio-inflate"]


def test_numba_is_imported_by_the_first_scan_not_by_the_ingest_code() -> None:
    # The fork server's preload (the ingest build among it) reaches every worker it forks, and the run's
    # own process imports the ingest code too: numba there (about 50 MiB with LLVM) would sit in
    # processes that never scan. A fresh interpreter, so no earlier test has imported it.
    import subprocess
    import sys

    code = (
        "import importlib, sys\n"
        "from pipelines.workers import FORKSERVER_PRELOAD\n"
        "for m in FORKSERVER_PRELOAD: importlib.import_module(m)\n"
        "print('numba' in sys.modules)\n"
        "from pipelines.ingest.formats import candump_scan\n"
        "candump_scan.load()\n"
        "print('numba' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "True"]
