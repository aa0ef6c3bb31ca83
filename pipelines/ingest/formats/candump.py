"""SocketCAN ``candump -L`` logs, plain or gzip: ``(1357045200.123456) can0 1DB#AABBCCDDEEFF0011``.

A chunk of text goes through the compiled scan (``candump_scan.py``: one pass over the bytes,
lines of any width, interface and id length), which reads every canonical data frame and hands
the other lines (garbage, CAN FD, remote frames, blanks, CR line ends) by position to the per-line
regex (``_parse_slow``). The regex is also the whole parse of the simple reference path, and is
where corrupt and CAN FD lines are found and reported with their line numbers. Text comes from
``textio.iter_text_chunks`` (ISA-L inflate in a helper thread on the fast path).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.formats import candump_scan as scan
from pipelines.ingest.formats.textio import iter_line_views, iter_text_chunks
from pipelines.ingest.frames import BusRead, FileTally, Frames, bulk_span

LINE_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#(R?)([0-9A-Fa-f]*)\s*$")
FD_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})##")
SCREEN_RE = re.compile(rb"^\s*\S+\s+[0-9A-Fa-f]{3,8}\s+\[\d\]")
MAX_REPORTED_LINES = 5
MIN_TS_US = 946_684_800 * 1_000_000  # 2000-01-01: earlier clocks are unset loggers


@dataclass
class ReadStats:
    """What one file held: lines, frames, corrupt lines (count and first line numbers)."""

    lines: int = 0
    frames: int = 0
    corrupt: int = 0
    corrupt_lines: list[int] = field(default_factory=list)
    skipped: int = 0  # remote frames and blank lines: valid lines the decoder does not use
    fd: int = 0  # CAN FD lines ("##") and classic lines with more than 8 data bytes: refused
    fd_lines: list[int] = field(default_factory=list)
    truncated: bool = False
    screen_lines: int = 0
    id_counts: dict[int, int] = field(default_factory=dict)  # every frame's id (for "wrong car?")

    def count_ids(self, can_id: np.ndarray) -> None:
        """Add the ids of parsed frames to ``id_counts`` (bincount: ids are mostly 11-bit)."""
        if len(can_id) == 0:
            return
        small = can_id < 4096
        counts = np.bincount(can_id[small], minlength=4096) if small.any() else np.zeros(0, np.int64)
        for i in np.flatnonzero(counts):
            self.id_counts[int(i)] = self.id_counts.get(int(i), 0) + int(counts[i])
        if not small.all():
            ids, n = np.unique(can_id[~small], return_counts=True)
            for i, k in zip(ids.tolist(), n.tolist(), strict=True):
                self.id_counts[i] = self.id_counts.get(i, 0) + k


def _line_bounds(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nl = np.flatnonzero(arr == 10)
    starts = np.empty(len(nl), dtype=np.int64)
    starts[:1] = 0
    starts[1:] = nl[:-1] + 1
    ends = nl.astype(np.int64)
    cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    if cr.any():
        ends = ends - cr
    return starts, ends


def _parse_slow(line: bytes) -> tuple[int, int, int, bytes] | str | None:
    """One line by regex: frame tuple, "skip" for a valid non-data frame (remote, blank), "fd" for a
    CAN FD line or a classic one with more than 8 data bytes, None for garbage."""
    m = LINE_RE.match(line)
    if m:
        if m.group(5):
            return "skip"
        if len(m.group(6)) > 16:
            return "fd"
        if len(m.group(6)) % 2:
            return None
        frac = m.group(2)[:6].ljust(6, b"0")
        ts = int(m.group(1)) * 1_000_000 + int(frac)
        return ts, int(m.group(4), 16), len(m.group(6)) // 2, bytes.fromhex(m.group(6).decode())
    if FD_RE.match(line):
        return "fd"
    if not line.strip():
        return "skip"
    return None


def _slow_lines(
    chunk: bytes | memoryview, spans: list[tuple[int, int, int]], first_line: int, stats: ReadStats
) -> tuple[np.ndarray, ...] | None:
    """Lines ``(start, end, index)`` of ``chunk`` through the regex: frames (as columns) or None.

    Counts corrupt, skipped and FD lines in ``stats`` with their first line numbers."""
    ts_l, id_l, dlc_l, data_l, ln_l = [], [], [], [], []
    for start, end, i in spans:
        line = bytes(chunk[start:end])  # a view's slice is no bytes: the regex groups must be
        r = _parse_slow(line)
        if r is None:
            stats.corrupt += 1
            if SCREEN_RE.match(line):
                stats.screen_lines += 1
            if len(stats.corrupt_lines) < MAX_REPORTED_LINES:
                stats.corrupt_lines.append(first_line + i)
        elif r == "fd":
            stats.fd += 1
            if len(stats.fd_lines) < MAX_REPORTED_LINES:
                stats.fd_lines.append(first_line + i)
        elif r == "skip":
            stats.skipped += 1
        else:
            ts, cid, dlc, payload = r  # type: ignore[misc]
            ts_l.append(ts)
            id_l.append(cid)
            dlc_l.append(dlc)
            data_l.append(payload.ljust(8, b"\0"))
            ln_l.append(i)
    if not ts_l:
        return None
    slow_ids = np.array(id_l, np.uint32)
    stats.count_ids(slow_ids)
    return (
        np.array(ts_l, np.int64),
        slow_ids,
        np.array(dlc_l, np.uint8),
        np.frombuffer(b"".join(data_l), np.uint8).reshape(-1, 8),
        np.array(ln_l, np.int64),
    )


def _scan_fast(
    chunk: bytes | memoryview, stats: ReadStats, wanted: np.ndarray | None
) -> tuple[list[tuple[np.ndarray, ...]], bool]:
    """The compiled scan of a chunk: the canonical lines' frames, then the rest through the regex.

    Also returns whether the first columns are the scan's (wanted 11-bit ids only) rather than the
    regex's (every id)."""
    buf = np.frombuffer(chunk, np.uint8)
    if not len(buf) or buf[-1] != 10:
        chunk = bytes(chunk) + b"\n"
        buf = np.frombuffer(chunk, np.uint8)
    found = scan.scan(buf, scan.wanted_lut(wanted))
    if found is None:  # mostly lines that are no frames (blank lines): the regex reads them all
        return _scan_regex(bytes(chunk), stats), False
    lines, cols, counts, ext, slow = found
    stats.lines += lines
    for i in np.flatnonzero(counts).tolist():
        stats.id_counts[i] = stats.id_counts.get(i, 0) + int(counts[i])
    for i, n in ext.items():
        stats.id_counts[i] = stats.id_counts.get(i, 0) + n
    out = [cols] if len(cols[0]) else []
    if len(slow):
        # a CR before the newline is no part of the line (as in _line_bounds)
        spans = [(a, b - (b > a and chunk[b - 1] == 13), i) for a, b, i in slow.tolist()]
        rest = _slow_lines(chunk, spans, 0, stats)
        if rest is not None:
            out.append(rest)
    return out, bool(out) and out[0] is cols


def _scan_regex(chunk: bytes, stats: ReadStats) -> list[tuple[np.ndarray, ...]]:
    """Every line of a chunk through the regex (the simple reference path)."""
    starts, ends = _line_bounds(np.frombuffer(chunk, dtype=np.uint8))
    stats.lines += len(starts)
    rest = _slow_lines(
        chunk, list(zip(starts.tolist(), ends.tolist(), range(len(starts)), strict=True)), 0, stats
    )
    return [rest] if rest is not None else []


def parse_chunk(
    chunk: bytes | memoryview,
    first_line: int,
    stats: ReadStats,
    wanted: np.ndarray | None = None,
    fast: bool = True,
) -> Frames:
    """Parse one text chunk (whole lines) into frames; ``first_line`` is the 1-based number of its
    first line (``chunk`` may be a view on the fast path). Frames whose id is not in ``wanted`` are
    counted but not kept. ``fast=False`` parses every line with the regex (the simple reference
    path)."""
    before = (len(stats.corrupt_lines), len(stats.fd_lines))
    cols, scanned = _scan_fast(chunk, stats, wanted) if fast else (_scan_regex(chunk, stats), False)
    # line numbers were counted from the chunk's start: make them the file's
    stats.corrupt_lines[before[0] :] = [first_line + i for i in stats.corrupt_lines[before[0] :]]
    stats.fd_lines[before[1] :] = [first_line + i for i in stats.fd_lines[before[1] :]]
    stats.frames = sum(stats.id_counts.values())
    if not cols:
        return Frames.empty()
    if len(cols) == 1:
        ts, can_id, dlc, data, line_idx = cols[0]
    else:
        ts, can_id, dlc, data, line_idx = (np.concatenate([c[k] for c in cols]) for k in range(5))
    # restore file order (the regex's lines come after the scan's): needed to see a clock jumping back
    order = None if len(cols) == 1 else np.argsort(line_idx, kind="stable")
    # the scan keeps only wanted 11-bit ids; extended ids and the regex's frames need the exact test
    if wanted is not None and (not scanned or len(cols) > 1 or bool((wanted >= 4096).any())):
        keep = np.isin(can_id, wanted)
        if not keep.all():
            order = np.flatnonzero(keep) if order is None else order[keep[order]]
    if order is not None:
        ts, can_id, dlc, data, line_idx = ts[order], can_id[order], dlc[order], data[order], line_idx[order]
    return Frames(ts, can_id, dlc, data, line_idx + first_line, np.zeros(len(ts), np.int16))


def iter_candump(
    path: Path, stats: ReadStats, wanted: np.ndarray | None = None, fast: bool = True
) -> Iterator[Frames]:
    """Frames of a ``candump -L`` file chunk by chunk, in file order (bounded memory).

    Updates ``stats`` as it goes (``stats.truncated`` once a cut gzip stream ends the file).
    ``fast=False`` is the simple reference path: zlib in the calling thread, regex per line.
    """
    # The scan in a third thread (inflate | scan | decode) was measured and left out: on two cores
    # shared with other work its hand-overs of the GIL cost more than the overlap gave
    # (docs/ingest.md, Where the time goes).
    line = 1
    pieces = iter_line_views(path, threaded=True) if fast else iter_text_chunks(path)
    for chunk, truncated in pieces:
        if truncated:
            stats.truncated = True
            return
        before = stats.lines
        fr = parse_chunk(chunk, line, stats, wanted, fast=fast)
        line += stats.lines - before
        if len(fr):
            yield fr


def _lines_issue(name: str, stats: ReadStats, lines: list[int], text: str, count: int) -> IngestIssue:
    """An issue naming the first lines of ``count`` (``{}`` in ``text``); an error if no frame was read."""
    shown = ", ".join(str(x) for x in lines) + (", ..." if count > len(lines) else "")
    return IngestIssue(
        name, lines[0] if lines else None, "warning" if stats.frames else "error", text.format(shown)
    )


def candump_issues(name: str, stats: ReadStats) -> list[IngestIssue]:
    """Issues of a read file: truncation, plain screen output, corrupt lines, refused CAN FD lines."""
    issues: list[IngestIssue] = []
    if stats.truncated:
        issues.append(
            IngestIssue(
                name,
                stats.lines + 1,
                "warning",
                f"gzip stream is truncated: kept the {stats.frames} frames before line {stats.lines + 1}",
            )
        )
    if stats.frames == 0 and stats.screen_lines > 0:
        issues.append(
            IngestIssue(
                name,
                stats.corrupt_lines[0] if stats.corrupt_lines else None,
                "error",
                "looks like plain candump screen output ('can0  1DB   [8]  ...') which has no "
                "timestamps; expected 'candump -L' lines like '(1357045200.123456) can0 1DB#0011...'",
            )
        )
    elif stats.corrupt:
        issues.append(
            _lines_issue(
                name,
                stats,
                stats.corrupt_lines,
                f"{stats.corrupt} line(s) are not candump -L frames and were skipped (lines {{}}); "
                "expected '(<epoch>.<usec>) <iface> <hex id>#<hex data>'",
                stats.corrupt,
            )
        )
    if stats.fd:
        issues.append(
            _lines_issue(
                name,
                stats,
                stats.fd_lines,
                f"{stats.fd} CAN FD line(s) refused (lines {{}}): a '##' frame or more than 8 data bytes; "
                "this decoder reads classic CAN, '(<epoch>.<usec>) <iface> <hex id>#<0-8 bytes hex>'",
                stats.fd,
            )
        )
    return issues


def _cannot_read(name: str, exc: OSError) -> IngestIssue:
    return IngestIssue(name, None, "error", f"cannot read the file ({exc})")


def read(path: Path, name: str, wanted: np.ndarray | None = None, fast: bool = True) -> BusRead:
    """Read a whole ``candump -L`` file (plain or gzip). Never raises on content: problems become issues.

    ``name`` is the file's name relative to the vehicle folder (used in messages). ``fast=False``
    is the simple reference path (regex per line). Counts: ``frames_read``, ``corrupt_line``.
    """
    stats = ReadStats()
    parts: list[Frames] = []
    issues: list[IngestIssue] = []
    try:
        parts = list(iter_candump(path, stats, wanted, fast=fast))
    except OSError as exc:
        issues.append(_cannot_read(name, exc))
    frames = Frames.concat(parts) if parts else Frames.empty()
    frames.files = [name]
    issues.extend(candump_issues(name, stats))
    return frames, {"frames_read": stats.frames, "corrupt_line": stats.corrupt}, issues


def chunks(path: Path, name: str, wanted: np.ndarray, tally: FileTally) -> Iterator[Frames]:
    """The wanted frames of a file chunk by chunk (fast parse, bounded memory); ``tally`` is complete
    once the iterator is exhausted. Frames read before an I/O error are kept."""
    stats = ReadStats()
    try:
        yield from iter_candump(path, stats, wanted)
    except OSError as exc:
        tally.issues.append(_cannot_read(name, exc))
    tally.issues.extend(candump_issues(name, stats))
    tally.frames_read, tally.corrupt_line, tally.id_counts = stats.frames, stats.corrupt, stats.id_counts


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """Span (µs) of the bulk of the first and last frames' timestamps of each text chunk (inflate only:
    a day's log is not parsed to be dated; ``frames.bulk_span`` leaves outliers out)."""
    seen: list[int] = []
    for chunk, _ in iter_text_chunks(path):
        lines = chunk.split(b"\n", 64)[:64] + chunk[-8192:].split(b"\n")[-64:]
        for ln in lines:
            m = LINE_RE.match(ln) or FD_RE.match(ln)  # an FD-only log is dated, then refused line by line
            if m:
                ts = int(m.group(1)) * 1_000_000 + int(m.group(2)[:6].ljust(6, b"0"))
                if ts >= MIN_TS_US:
                    seen.append(ts)
    return bulk_span(seen)  # an early timestamp or a clock jump is no day of the file


def sniff_candump(head: bytes) -> str | None:
    """'candump' if the first lines are candump -L frames, 'candump_screen' for screen output."""
    lines = [ln for ln in head.splitlines()[:20] if ln.strip()]
    if not lines:
        return None
    hits = sum(1 for ln in lines if LINE_RE.match(ln) or FD_RE.match(ln))
    if hits >= max(1, len(lines) // 2):
        return "candump"
    if sum(1 for ln in lines if SCREEN_RE.match(ln)) >= max(1, len(lines) // 2):
        return "candump_screen"
    return None


def recognise(path: Path, head: bytes, first_line: str) -> bool | str:
    """A candump -L log; plain candump screen output (no timestamps) is refused with what to log."""
    kind = sniff_candump(head)
    if kind == "candump_screen":
        return (
            "plain candump screen output ('can0  1DB   [8]  ...') has no timestamps; "
            "expected 'candump -L' lines like '(1357045200.123456) can0 1DB#...'"
        )
    return kind == "candump"
