"""SocketCAN ``candump -L`` logs, plain or gzip: ``(1357045200.123456) can0 1DB#AABBCCDDEEFF0011``.

A chunk of text is parsed in two ways at once: groups of lines of one width go through the SWAR
kernel (``candump_swar.py``: each line read as 64-bit words against the group's fixed-width
layout), and lines that do not fit (garbage, CAN FD, remote frames, odd layouts) go through the
per-line regex (``_parse_slow``), which is also the whole parse of the simple reference path and is
where corrupt lines are found and reported with their line number. Text comes from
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
from pipelines.ingest.formats import candump_swar as swar
from pipelines.ingest.formats.textio import iter_text_chunks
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
    skipped: int = 0  # remote / FD / error frames: valid lines the decoder does not use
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
    """One line by regex: frame tuple, "skip" for a valid non-data frame, None for garbage."""
    m = LINE_RE.match(line)
    if m:
        if m.group(5) or len(m.group(6)) % 2 or len(m.group(6)) > 16:
            return "skip" if m.group(5) else None
        frac = m.group(2)[:6].ljust(6, b"0")
        ts = int(m.group(1)) * 1_000_000 + int(frac)
        return ts, int(m.group(4), 16), len(m.group(6)) // 2, bytes.fromhex(m.group(6).decode())
    if FD_RE.match(line):
        return "skip"
    if not line.strip():
        return "skip"
    return None


def _parse_one_width(
    chunk: bytes, arr: np.ndarray, first_line: int, stats: ReadStats, wanted: np.ndarray | None
) -> Frames | None:
    """The common chunk: every line as wide as the first and all fit its layout; else None.

    Checks the newline at every line end only (no scan of every byte for newlines): a line that
    held an extra newline would fail its layout (a newline is never a digit, hex digit, separator
    or interface character), and then the chunk is parsed the general way.
    """
    width = chunk.find(b"\n") + 1
    n = len(chunk) // width if width > 10 else 0
    if n < swar.MIN_GROUP or n * width != len(chunk) or not bool(np.all(arr[width - 1 :: width] == 10)):
        return None
    tpl = swar.template(chunk[: width - 1])
    if tpl is None:
        return None
    probe = ReadStats()
    ok, all_ids, (ts, ids, dlc, data, idx) = swar.parse_group(
        swar.Rows(arr, np.arange(n, dtype=np.int64) * width),
        swar.layout(width - 1, tpl),
        swar.wanted_lut(wanted),
    )
    if not ok.all():
        return None
    probe.count_ids(all_ids)
    for i, k in probe.id_counts.items():
        stats.id_counts[i] = stats.id_counts.get(i, 0) + k
    stats.lines += n
    stats.frames = sum(stats.id_counts.values())
    if wanted is not None and (wanted >= 4096).any():
        keep = np.isin(ids, wanted)
        ts, ids, dlc, data, idx = ts[keep], ids[keep], dlc[keep], data[keep], idx[keep]
    return Frames(ts, ids, dlc, data, idx + first_line, np.zeros(len(ts), np.int16))


def parse_chunk(
    chunk: bytes,
    first_line: int,
    stats: ReadStats,
    wanted: np.ndarray | None = None,
    fast: bool = True,
) -> Frames:
    """Parse one text chunk (whole lines) into frames; ``first_line`` is the 1-based number of its
    first line. Frames whose id is not in ``wanted`` are counted but not kept. ``fast=False`` parses
    every line with the regex (the simple reference path)."""
    arr = np.frombuffer(chunk, dtype=np.uint8)
    if fast:
        quick = _parse_one_width(chunk, arr, first_line, stats, wanted)
        if quick is not None:
            return quick
    starts, ends = _line_bounds(arr)
    n = len(starts)
    stats.lines += n
    lengths = ends - starts
    done = np.zeros(n, dtype=bool)
    cols: list[tuple[np.ndarray, ...]] = []
    lut = swar.wanted_lut(wanted)
    if fast:
        uniq, counts = np.unique(lengths, return_counts=True) if n else (np.zeros(0, np.int64), [])
        if len(uniq) == 1:
            groups = [np.arange(n)]  # one width: no per-length selection
        else:
            groups = [
                np.flatnonzero(lengths == ln)
                for ln, c in zip(uniq, counts, strict=True)
                if c >= swar.MIN_GROUP
            ]
        for sel in groups:
            length = int(lengths[sel[0]])
            if length < 10 or len(sel) < swar.MIN_GROUP:
                continue
            todo = sel
            for _ in range(swar.MAX_LAYOUTS):
                s0 = int(starts[todo[0]])
                tpl = swar.template(chunk[s0 : s0 + length])
                if tpl is None:
                    break
                ok, all_ids, (ts, ids, dlc, data, idx) = swar.parse_group(
                    swar.Rows(arr, starts[todo]), swar.layout(length, tpl), lut
                )
                fit = todo[ok]
                done[fit] = True
                stats.count_ids(all_ids)
                if len(ts):
                    cols.append((ts, ids, dlc, data, todo[idx]))
                todo = todo[~ok]
                if len(todo) < swar.MIN_GROUP:
                    break
    rest = np.flatnonzero(~done)
    if len(rest):
        ts_l, id_l, dlc_l, data_l, ln_l = [], [], [], [], []
        for i in rest.tolist():
            line = chunk[starts[i] : ends[i]]
            r = _parse_slow(line)
            if r is None:
                stats.corrupt += 1
                if SCREEN_RE.match(line):
                    stats.screen_lines += 1
                if len(stats.corrupt_lines) < MAX_REPORTED_LINES:
                    stats.corrupt_lines.append(first_line + i)
            elif r == "skip":
                stats.skipped += 1
            else:
                ts, cid, dlc, payload = r  # type: ignore[misc]
                ts_l.append(ts)
                id_l.append(cid)
                dlc_l.append(dlc)
                data_l.append(payload.ljust(8, b"\0"))
                ln_l.append(i)
        if ts_l:
            slow_ids = np.array(id_l, np.uint32)
            stats.count_ids(slow_ids)
            cols.append(
                (
                    np.array(ts_l, np.int64),
                    slow_ids,
                    np.array(dlc_l, np.uint8),
                    np.frombuffer(b"".join(data_l), np.uint8).reshape(-1, 8),
                    np.array(ln_l, np.int64),
                )
            )
    stats.frames = sum(stats.id_counts.values())
    if not cols:
        return Frames.empty()
    if len(cols) == 1:
        ts, can_id, dlc, data, line_idx = cols[0]
    else:
        ts, can_id, dlc, data, line_idx = (np.concatenate([c[k] for c in cols]) for k in range(5))
    # restore file order (groups were parsed by length): needed to see a clock jumping back
    order = None if len(cols) == 1 else np.argsort(line_idx, kind="stable")
    if wanted is not None:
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
    line = 1
    for chunk, truncated in iter_text_chunks(path, threaded=fast):
        if truncated:
            stats.truncated = True
            return
        before = stats.lines
        fr = parse_chunk(chunk, line, stats, wanted, fast=fast)
        line += stats.lines - before
        if len(fr):
            yield fr


def candump_issues(name: str, stats: ReadStats) -> list[IngestIssue]:
    """Issues of a read file: truncation, plain screen output, corrupt lines."""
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
        shown = ", ".join(str(x) for x in stats.corrupt_lines)
        issues.append(
            IngestIssue(
                name,
                stats.corrupt_lines[0] if stats.corrupt_lines else None,
                "warning" if stats.frames else "error",
                f"{stats.corrupt} line(s) are not candump -L frames and were skipped (lines {shown}"
                f"{', ...' if stats.corrupt > len(stats.corrupt_lines) else ''}); expected "
                "'(<epoch>.<usec>) <iface> <hex id>#<hex data>'",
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
            m = LINE_RE.match(ln)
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
