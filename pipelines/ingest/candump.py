"""SocketCAN ``candump -L`` logs, plain or gzip: ``(1357045200.123456) can0 1DB#AABBCCDDEEFF0011``.

The parse is vectorised: the text is cut into lines, lines of equal length are gathered into a
2-D byte array, and when they share the layout of the group's first line their timestamp, id and
payload are read column-wise through lookup tables. Lines that do not fit (garbage, CAN FD,
remote frames) go through a per-line regex fallback, which is where corrupt lines are found
and reported with their line number.
"""

from __future__ import annotations

import re
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.frames import Frames

CHUNK_BYTES = 16 << 20  # decompressed text per parse step: bounds memory on a full-rate day
_MIN_GROUP = 32  # below this many lines of one length the regex path is as fast
_HEX = np.full(256, 255, dtype=np.uint8)
for _c in b"0123456789":
    _HEX[_c] = _c - 48
for _c in b"abcdef":
    _HEX[_c] = _c - 87
for _c in b"ABCDEF":
    _HEX[_c] = _c - 55
_LINE_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#(R?)([0-9A-Fa-f]*)\s*$")
_FD_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})##")
SCREEN_RE = re.compile(rb"^\s*\S+\s+[0-9A-Fa-f]{3,8}\s+\[\d\]")
MAX_REPORTED_LINES = 5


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


def iter_text_chunks(path: Path, chunk_bytes: int = CHUNK_BYTES) -> Iterator[tuple[bytes, bool]]:
    """Decompressed text in pieces that end on a line break; yields (chunk, truncated_flag).

    A truncated gzip yields what decompressed cleanly and then a final (b"", True); the partial
    last line of a truncated stream is dropped (it is cut, not a frame).
    """
    with open(path, "rb") as fh:
        magic = fh.read(2)
        fh.seek(0)
        gz = magic == b"\x1f\x8b"
        dec = zlib.decompressobj(wbits=47) if gz else None
        rest = b""
        truncated = False
        while True:
            raw = fh.read(chunk_bytes // 4 if gz else chunk_bytes)
            if not raw:
                break
            if dec is not None:
                try:
                    text = dec.decompress(raw)
                    while dec.eof and dec.unused_data:  # concatenated gzip members
                        nxt = dec.unused_data
                        dec = zlib.decompressobj(wbits=47)
                        text += dec.decompress(nxt)
                except zlib.error:
                    truncated = True
                    text = b""
            else:
                text = raw
            buf = rest + text
            cut = buf.rfind(b"\n") + 1
            rest = buf[cut:]
            if cut:
                yield buf[:cut], False
            if truncated:
                break
        if dec is not None and not dec.eof:
            truncated = True
        if rest and not truncated:
            yield rest + b"\n", False
        if truncated:
            yield b"", True


def _line_bounds(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    nl = np.flatnonzero(arr == 10)
    starts = np.r_[0, nl[:-1] + 1].astype(np.int64)
    ends = nl.astype(np.int64)
    cr = (ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13)
    ends = ends - cr
    return starts, ends


def _template(line: bytes) -> tuple[int, int, int, int, int] | None:
    """Positions (dot, close paren, iface end, hash, data end) of a plain 11/29-bit data frame line."""
    m = re.match(rb"^\((\d+)\.(\d+)\) (\S+) ([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]{0,16})$", line)
    if not m or len(m.group(5)) % 2:
        return None
    return m.end(1), m.end(2), m.end(3), m.end(4), m.end(5)


def _digits(values: np.ndarray) -> np.ndarray:
    """Decimal number per row from a (n, k) array of digit values 0-9 (int64)."""
    out = np.zeros(values.shape[0], dtype=np.int64)
    for j in range(values.shape[1]):
        out = out * 10 + values[:, j]
    return out


def _gather(arr: np.ndarray, starts: np.ndarray, length: int) -> np.ndarray:
    """(n, length) uint8 matrix of the lines starting at ``starts`` (a view when they are back to back)."""
    n = len(starts)
    s0 = int(starts[0])
    if n == 1 or (int(starts[-1]) - s0 == (n - 1) * (length + 1) and np.all(np.diff(starts) == length + 1)):
        # contiguous lines of equal length: a strided view, no copy
        return np.lib.stride_tricks.as_strided(arr[s0:], shape=(n, length), strides=(length + 1, 1))
    windows = np.lib.stride_tricks.sliding_window_view(arr, length)
    return windows[starts]


def _parse_group(
    arr: np.ndarray, starts: np.ndarray, length: int, tpl: tuple[int, int, int, int, int]
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Parse lines of one length and layout; returns (mask of lines that fit, column arrays)."""
    dot, close, iface_end, hsh, end = tpl
    block = _gather(arr, starts, length)
    ok = (block[:, 0] == 40) & (block[:, dot] == 46) & (block[:, close] == 41) & (block[:, close + 1] == 32)
    ok &= (block[:, iface_end] == 32) & (block[:, hsh] == 35)
    sec_v = _HEX[block[:, 1:dot]]
    frac_v = _HEX[block[:, dot + 1 : close]]
    hexv = _HEX[block[:, iface_end + 1 : hsh]]
    nib = _HEX[block[:, hsh + 1 : end]]
    ok &= (sec_v.max(axis=1) <= 9) & (frac_v.max(axis=1) <= 9)
    ok &= (hexv.max(axis=1, initial=0) != 255) & (nib.max(axis=1, initial=0) != 255)
    if not ok.all():
        sec_v, frac_v, hexv, nib = sec_v[ok], frac_v[ok], hexv[ok], nib[ok]
    sec = _digits(sec_v)
    frac_w = close - dot - 1
    frac = _digits(frac_v)
    us = frac * 10 ** (6 - frac_w) if frac_w <= 6 else frac // 10 ** (frac_w - 6)
    ts = sec * 1_000_000 + us
    can_id = np.zeros(len(ts), dtype=np.uint32)
    for j in range(hexv.shape[1]):
        can_id = (can_id << np.uint32(4)) | hexv[:, j]
    nbytes = (end - hsh - 1) // 2
    data = np.zeros((len(ts), 8), dtype=np.uint8)
    if nbytes:
        data[:, :nbytes] = (nib[:, 0::2] << 4) | nib[:, 1::2]
    dlc = np.full(len(ts), nbytes, dtype=np.uint8)
    return ok, (ts, can_id, dlc, data)


def _parse_slow(line: bytes) -> tuple[int, int, int, bytes] | str | None:
    """One line by regex: frame tuple, "skip" for a valid non-data frame, None for garbage."""
    m = _LINE_RE.match(line)
    if m:
        if m.group(5) or len(m.group(6)) % 2 or len(m.group(6)) > 16:
            return "skip" if m.group(5) else None
        frac = m.group(2)[:6].ljust(6, b"0")
        ts = int(m.group(1)) * 1_000_000 + int(frac)
        return ts, int(m.group(4), 16), len(m.group(6)) // 2, bytes.fromhex(m.group(6).decode())
    if _FD_RE.match(line):
        return "skip"
    if not line.strip():
        return "skip"
    return None


def parse_chunk(chunk: bytes, first_line: int, stats: ReadStats, wanted: np.ndarray | None = None) -> Frames:
    """Parse one text chunk (whole lines) into frames; ``first_line`` is the 1-based number of its
    first line. Frames whose id is not in ``wanted`` are counted but not kept."""
    arr = np.frombuffer(chunk, dtype=np.uint8)
    starts, ends = _line_bounds(arr)
    n = len(starts)
    stats.lines += n
    lengths = ends - starts
    done = np.zeros(n, dtype=bool)
    cols: list[tuple[np.ndarray, ...]] = []
    line_no: list[np.ndarray] = []
    uniq, counts = np.unique(lengths, return_counts=True)
    for length, count in zip(uniq, counts, strict=True):
        if count < _MIN_GROUP or length < 10:
            continue
        sel = np.flatnonzero(lengths == length)
        tpl = _template(chunk[starts[sel[0]] : ends[sel[0]]])
        if tpl is None:
            continue
        ok, c = _parse_group(arr, starts[sel], int(length), tpl)
        done[sel[ok]] = True
        cols.append(c)
        line_no.append(sel[ok])
    rest = np.flatnonzero(~done)
    if len(rest):
        ts_l, id_l, dlc_l, data_l, ln_l = [], [], [], [], []
        for i in rest:
            line = chunk[starts[i] : ends[i]]
            r = _parse_slow(line)
            if r is None:
                stats.corrupt += 1
                if SCREEN_RE.match(line):
                    stats.screen_lines += 1
                if len(stats.corrupt_lines) < MAX_REPORTED_LINES:
                    stats.corrupt_lines.append(first_line + int(i))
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
            cols.append(
                (
                    np.array(ts_l, np.int64),
                    np.array(id_l, np.uint32),
                    np.array(dlc_l, np.uint8),
                    np.frombuffer(b"".join(data_l), np.uint8).reshape(-1, 8),
                )
            )
            line_no.append(np.array(ln_l, np.int64))
    if not cols:
        return Frames.empty()
    ts = np.concatenate([c[0] for c in cols])
    can_id = np.concatenate([c[1] for c in cols])
    dlc = np.concatenate([c[2] for c in cols])
    data = np.concatenate([c[3] for c in cols])
    lines = np.concatenate(line_no) + first_line
    # restore file order (groups were parsed by length): needed to see a clock jumping back
    order = np.arange(len(lines)) if len(cols) == 1 else np.argsort(lines, kind="stable")
    stats.frames += len(ts)
    if wanted is not None:
        order = order[np.isin(can_id[order], wanted)]
    return Frames(
        ts[order], can_id[order], dlc[order], data[order], lines[order], np.zeros(len(order), np.int16)
    )


def read_candump(
    path: Path, name: str, wanted: np.ndarray | None = None
) -> tuple[Frames, ReadStats, list[IngestIssue]]:
    """Read a ``candump -L`` file (plain or gzip). Never raises on content: problems become issues.

    ``name`` is the file's name relative to the vehicle folder (used in messages).
    """
    stats = ReadStats()
    parts: list[Frames] = []
    issues: list[IngestIssue] = []
    line = 1
    try:
        for chunk, truncated in iter_text_chunks(path):
            if truncated:
                stats.truncated = True
                break
            before = stats.lines
            fr = parse_chunk(chunk, line, stats, wanted)
            line += stats.lines - before
            if len(fr):
                parts.append(fr)
    except OSError as exc:
        issues.append(IngestIssue(name, None, "error", f"cannot read the file ({exc})"))
    frames = Frames.concat(parts) if parts else Frames.empty()
    frames.files = [name]
    if stats.truncated:
        issues.append(
            IngestIssue(
                name,
                line,
                "warning",
                f"gzip stream is truncated: kept the {stats.frames} frames before line {line}",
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
    return frames, stats, issues


def sniff_candump(head: bytes) -> str | None:
    """'candump' if the first lines are candump -L frames, 'candump_screen' for screen output."""
    lines = [ln for ln in head.splitlines()[:20] if ln.strip()]
    if not lines:
        return None
    hits = sum(1 for ln in lines if _LINE_RE.match(ln) or _FD_RE.match(ln))
    if hits >= max(1, len(lines) // 2):
        return "candump"
    if sum(1 for ln in lines if SCREEN_RE.match(ln)) >= max(1, len(lines) // 2):
        return "candump_screen"
    return None
