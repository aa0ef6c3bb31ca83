"""SocketCAN ``candump -L`` logs, plain or gzip: ``(1357045200.123456) can0 1DB#AABBCCDDEEFF0011``.

The parse is vectorised and touches each line as a handful of 64-bit words instead of byte by
byte: newlines are found in one pass, lines of equal length are checked against the layout of
the group's first line (a fixed-width template), and every 8-byte word of every line is
validated with SWAR bit tricks (digits, hex digits, literal separators, a non-blank interface
name) in a few uint64 operations. Timestamps, ids and payloads are then read from words that end
on each field's last character. Only frames whose id is wanted get their timestamp and payload
decoded. Lines that do not fit (garbage, CAN FD, remote frames, odd layouts) go through the
per-line regex (``_parse_slow``), which is also the whole parse of the simple reference path and
is where corrupt lines are found and reported with their line number.

Decompression uses ISA-L (``isal``, installed with asammdf) when it is there, about three times
faster than zlib, and runs in a helper thread so that it overlaps the parse (both release the GIL).
"""

from __future__ import annotations

import queue
import re
import threading
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.frames import Frames

try:  # ISA-L inflate: same stream format as zlib, ~3x the speed
    from isal import isal_zlib as _inflate
except ImportError:  # pragma: no cover - isal comes with asammdf, a project dependency
    _inflate = zlib  # type: ignore[assignment]

CHUNK_BYTES = 1 << 20  # decompressed text per parse step: its word arrays stay in the CPU caches
_MIN_GROUP = 32  # below this many lines of one length the regex path is as fast
_MAX_LAYOUTS = 4  # layouts tried per line length before the rest goes to the regex
_LINE_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})#(R?)([0-9A-Fa-f]*)\s*$")
_FD_RE = re.compile(rb"^\s*\((\d+)\.(\d+)\)\s+(\S+)\s+([0-9A-Fa-f]{1,8})##")
_TEMPLATE_RE = re.compile(rb"^\((\d+)\.(\d+)\) (\S+) ([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]{0,16})$")
SCREEN_RE = re.compile(rb"^\s*\S+\s+[0-9A-Fa-f]{3,8}\s+\[\d\]")
MAX_REPORTED_LINES = 5
_U64 = np.uint64


def _rep(byte: int) -> np.uint64:
    """``byte`` in each of the 8 bytes of a uint64."""
    return _U64(int.from_bytes(bytes([byte]) * 8, "little"))


_R30, _R0F, _R01, _R80, _R7F, _RF0, _R06, _R20 = (
    _rep(b) for b in (0x30, 0x0F, 0x01, 0x80, 0x7F, 0xF0, 0x06, 0x20)
)
_EVEN = _U64(0x00FF00FF00FF00FF)
_EVEN16 = _U64(0x0000FFFF0000FFFF)
_LOW32 = _U64(0xFFFFFFFF)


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


def _decompressed(path: Path, chunk_bytes: int) -> Iterator[tuple[bytes, bool]]:
    """Raw decompressed (or plain) pieces of a file; the last item is (b"", True) if truncated."""
    with open(path, "rb") as fh:
        magic = fh.read(2)
        fh.seek(0)
        if magic != b"\x1f\x8b":
            while raw := fh.read(chunk_bytes):
                yield raw, False
            return
        dec = _inflate.decompressobj(wbits=47)
        # compressed input is ~5x smaller than its text: read a quarter chunk at a time
        while raw := fh.read(chunk_bytes // 4):
            try:
                text = dec.decompress(raw)
                while dec.eof and dec.unused_data:  # concatenated gzip members
                    nxt = dec.unused_data
                    dec = _inflate.decompressobj(wbits=47)
                    text += dec.decompress(nxt)
            except (zlib.error, _inflate.error):
                yield b"", True
                return
            yield text, False
        if not dec.eof:
            yield b"", True


def _prefetch(items: Iterator[tuple[bytes, bool]], depth: int = 2) -> Iterator[tuple[bytes, bool]]:
    """Run ``items`` in a helper thread, ``depth`` items ahead: decompression overlaps the parse."""
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def work() -> None:
        try:
            for item in items:
                while not stop.is_set():
                    try:
                        q.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            q.put(done)
        except BaseException as exc:  # handed to the consumer, raised there
            q.put(exc)

    t = threading.Thread(target=work, name="candump-inflate", daemon=True)
    t.start()
    try:
        while True:
            item = q.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()  # the consumer stopped early: let the worker finish
        while t.is_alive():
            try:
                q.get_nowait()
            except queue.Empty:
                t.join(0.05)


def iter_text_chunks(
    path: Path, chunk_bytes: int | None = None, threaded: bool = False
) -> Iterator[tuple[bytes, bool]]:
    """Decompressed text in pieces that end on a line break; yields (chunk, truncated_flag).

    A truncated gzip yields what decompressed cleanly and then a final (b"", True); the partial
    last line of a truncated stream is dropped (it is cut, not a frame). ``threaded`` decompresses
    in a helper thread.
    """
    pieces = _decompressed(path, chunk_bytes or CHUNK_BYTES)
    if threaded:
        pieces = _prefetch(pieces)
    rest = b""
    for text, truncated in pieces:
        if truncated:
            yield b"", True
            return
        buf = rest + text if rest else text
        cut = buf.rfind(b"\n") + 1
        rest = buf[cut:]
        if cut:
            yield (buf[:cut] if cut < len(buf) else buf), False
    if rest:
        yield rest + b"\n", False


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


# ------------------------------------------------------------------------------ fixed-width layout
@dataclass(frozen=True)
class _Layout:
    """One line shape: field positions and, per 8-byte word of the line, what each byte must be.

    ``checks`` holds (column, literal mask, literal value, digit mask, hex mask, non-blank mask)
    per word; masks select bytes (0xFF) of the little-endian word that starts at ``column``.
    """

    length: int
    dot: int
    close: int
    iface_end: int
    hsh: int
    end: int
    checks: tuple[tuple[int, np.uint64, np.uint64, np.uint64, np.uint64, np.uint64], ...]


def _template(line: bytes) -> tuple[int, int, int, int, int] | None:
    """Positions (dot, close paren, iface end, hash, data end) of a plain 11/29-bit data frame line."""
    m = _TEMPLATE_RE.match(line)
    if not m or len(m.group(5)) % 2:
        return None
    return m.end(1), m.end(2), m.end(3), m.end(4), m.end(5)


@lru_cache(maxsize=64)
def _layout(length: int, tpl: tuple[int, int, int, int, int]) -> _Layout:
    dot, close, iface_end, hsh, end = tpl
    kind: list[str | int] = ["digit"] * length  # per column: a literal byte value or a class
    kind[0] = ord("(")
    kind[dot] = ord(".")
    kind[close] = ord(")")
    kind[close + 1] = ord(" ")
    for c in range(close + 2, iface_end):
        kind[c] = "nonblank"
    kind[iface_end] = ord(" ")
    for c in range(iface_end + 1, hsh):
        kind[c] = "hex"
    kind[hsh] = ord("#")
    for c in range(hsh + 1, end):
        kind[c] = "hex"
    cols = list(range(0, length - 7, 8))
    if length % 8:
        cols.append(length - 8)  # the last word overlaps the one before (lines are >= 10 bytes)
    checks = []
    for col in cols:
        lm = lv = dm = hm = im = 0
        for b in range(8):
            c = col + b
            if c < 0:
                continue
            k = kind[c]
            sh = 8 * b
            if isinstance(k, int):
                lm |= 0xFF << sh
                lv |= k << sh
            elif k == "digit":
                dm |= 0xFF << sh
            elif k == "hex":
                hm |= 0xFF << sh
            else:
                im |= 0xFF << sh
        checks.append((col, _U64(lm), _U64(lv), _U64(dm), _U64(hm), _U64(im)))
    return _Layout(length, dot, close, iface_end, hsh, end, tuple(checks))


class _Rows:
    """64-bit words at a fixed column of selected lines of a chunk (every word lies inside its line)."""

    def __init__(self, pad: np.ndarray, starts: np.ndarray) -> None:
        self.pad = pad
        self.starts = starts  # offsets into ``pad`` of each line's first byte
        n = len(starts)
        width = int(starts[1] - starts[0]) if n > 1 else 0
        # Lines back to back with one width: a strided view, no gather (the common case).
        self.stride = (
            width
            if n > 1
            and width > 0
            and int(starts[-1] - starts[0]) == (n - 1) * width
            and bool(np.all(np.diff(starts) == width))
            else 0
        )
        self.any_word = np.ndarray(shape=(len(pad) - 7,), dtype="<u8", buffer=pad, strides=(1,))

    def word(self, col: int) -> np.ndarray:
        """The little-endian uint64 of bytes col..col+7 of each line (a new contiguous array)."""
        if self.stride:
            view = np.ndarray(
                shape=(len(self.starts),),
                dtype="<u8",
                buffer=self.pad,
                offset=int(self.starts[0]) + col,
                strides=(self.stride,),
            )
            return np.ascontiguousarray(view)
        return self.any_word[self.starts + col]

    def subset(self, keep: np.ndarray) -> _Rows:
        """The same words for a subset of the lines."""
        return _Rows(self.pad, self.starts[keep])


def _check_word(x: np.ndarray, lm: np.uint64, lv: np.uint64, dm: np.uint64, hm: np.uint64, im: np.uint64):
    """Rows whose word ``x`` has the literal bytes, digits, hex digits and non-blank bytes required."""
    ok = None
    if lm:
        ok = (x & lm) == lv
    if dm:
        d = x & dm
        # high nibble 3 and low nibble <= 9 (adding 6 must not carry into the high nibble)
        r = ((d & _RF0) == (_R30 & dm)) & (((d + (_R06 & dm)) & _RF0) == (_R30 & dm))
        ok = r if ok is None else ok & r
    if hm:
        h = x & hm
        ascii_ok = (h & _R80) == 0  # the range tests below assume bytes < 0x80
        digit = (h + (_rep(0x80 - 0x30) & hm)) & ~(h + (_rep(0x7F - 0x39) & hm))
        low = h | (_R20 & hm)  # fold A-F onto a-f
        letter = (low + (_rep(0x80 - 0x61) & hm)) & ~(low + (_rep(0x7F - 0x66) & hm))
        r = ascii_ok & (((digit | letter) & _R80 & hm) == (_R80 & hm))
        ok = r if ok is None else ok & r
    if im:
        i = x & im
        high = i & _R80  # bytes >= 0x80 are not blanks either
        above = ((i & _R7F) + (_rep(0x7F - 0x20) & im)) & _R80  # low 7 bits > 0x20
        r = ((high | above) & _R80 & im) == (_R80 & im)
        ok = r if ok is None else ok & r
    return ok


def _digits_at(rows: _Rows, start: int, k: int) -> np.ndarray:
    """The k-digit decimal field starting at column ``start`` (k <= 8), as int64.

    The word is read forward from the field (it never starts before the line) and shifted so the
    digits fill its top bytes; the bytes shifted in read as "0".
    """
    x = rows.word(start)
    if k < 8:
        fill = 8 * (8 - k)
        x = (x << _U64(fill)) | (_R30 & _U64((1 << fill) - 1))
    x = x - _R30
    x = (x * _U64(10) + (x >> _U64(8))) & _EVEN
    x = (x * _U64(100) + (x >> _U64(16))) & _EVEN16
    x = (x * _U64(10000) + (x >> _U64(32))) & _LOW32
    return x.astype(np.int64)


def _number(rows: _Rows, start: int, end: int) -> np.ndarray:
    """Decimal field ``[start, end)`` (up to 18 digits) as int64."""
    out: np.ndarray | None = None
    while start < end:
        k = min(8, end - start)
        part = _digits_at(rows, start, k)
        out = part if out is None else out * 10**k + part
        start += k
    return out if out is not None else np.zeros(len(rows.starts), dtype=np.int64)


def _nibbles(x: np.ndarray) -> np.ndarray:
    """Hex digit values of each byte of a word of hex characters ('0'-'9', 'A'-'F', 'a'-'f')."""
    return (x & _R0F) + _U64(9) * ((x >> _U64(6)) & _R01)


def _hex_id(rows: _Rows, start: int, end: int) -> np.ndarray:
    """The hex id field ``[start, end)`` (3 or 8 digits) as uint32."""
    k = end - start
    nib = _nibbles(rows.word(end - 8))
    out = np.zeros(len(rows.starts), dtype=np.uint64)
    for j in range(k):  # byte 8-k+j holds digit j (most significant first)
        out |= ((nib >> _U64(8 * (8 - k + j))) & _U64(0xF)) << _U64(4 * (k - 1 - j))
    return out.astype(np.uint32)


def _payload(rows: _Rows, start: int, end: int) -> np.ndarray:
    """(n, 8) uint8 payload from the hex field ``[start, end)``, zero-padded to 8 bytes."""
    le = np.zeros(len(rows.starts), dtype=np.uint64)
    shift = 0
    a = start
    while a < end:
        k = min(8, end - a)
        x = rows.word(a + k - 8)
        if k < 8:
            x = x >> _U64(8 * (8 - k))  # the piece's characters into the low bytes
        nib = _nibbles(x)
        t = ((nib << _U64(4)) | (nib >> _U64(8))) & _EVEN  # two nibbles -> one byte, even lanes
        t = (t | (t >> _U64(8))) & _EVEN16
        t = (t | (t >> _U64(16))) & _LOW32
        le |= t << _U64(shift)
        shift += 4 * k
        a += k
    return le.view(np.uint8).reshape(-1, 8)


def _parse_group(
    rows: _Rows, lay: _Layout, wanted_lut: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """Lines of one length against one layout.

    Returns (mask of lines that fit, ids of those lines, columns (ts, id, dlc, data) of the fitting
    lines whose id is wanted, and as 5th column their index among ``rows``).
    """
    ok = None
    for col, lm, lv, dm, hm, im in lay.checks:
        r = _check_word(rows.word(col), lm, lv, dm, hm, im)
        ok = r if ok is None else ok & r
    assert ok is not None
    fit = np.flatnonzero(ok)
    good = rows if len(fit) == len(ok) else rows.subset(fit)
    can_id = _hex_id(good, lay.iface_end + 1, lay.hsh)
    if wanted_lut is not None:
        keep = np.flatnonzero(wanted_lut[np.minimum(can_id, len(wanted_lut) - 1)])
        sel = good if len(keep) == len(can_id) else good.subset(keep)
        idx = fit[keep]
        ids = can_id[keep]
    else:
        sel, idx, ids = good, fit, can_id
    sec = _number(sel, 1, lay.dot)
    frac_w = lay.close - lay.dot - 1
    if frac_w <= 6:
        us = _number(sel, lay.dot + 1, lay.close) * 10 ** (6 - frac_w)
    else:  # more than µs digits: truncated, like the regex path
        us = _number(sel, lay.dot + 1, lay.dot + 7)
    ts = sec * 1_000_000 + us
    nbytes = (lay.end - lay.hsh - 1) // 2
    data = _payload(sel, lay.hsh + 1, lay.end) if nbytes else np.zeros((len(ts), 8), np.uint8)
    dlc = np.full(len(ts), nbytes, dtype=np.uint8)
    return ok, can_id, (ts, ids, dlc, data, idx)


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


def _wanted_lut(wanted: np.ndarray | None) -> np.ndarray | None:
    """Boolean table over 12-bit ids (3 hex digits); the last entry stands for every larger id."""
    if wanted is None:
        return None
    lut = np.zeros(4097, dtype=bool)
    small = wanted[wanted < 4096]
    lut[small] = True
    if (wanted >= 4096).any():
        lut[4096] = True  # extended ids: decided after the table by an exact isin
    return lut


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
    if n < _MIN_GROUP or n * width != len(chunk) or not bool(np.all(arr[width - 1 :: width] == 10)):
        return None
    tpl = _template(chunk[: width - 1])
    if tpl is None:
        return None
    probe = ReadStats()
    ok, all_ids, (ts, ids, dlc, data, idx) = _parse_group(
        _Rows(arr, np.arange(n, dtype=np.int64) * width), _layout(width - 1, tpl), _wanted_lut(wanted)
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
    lut = _wanted_lut(wanted)
    if fast:
        uniq, counts = np.unique(lengths, return_counts=True) if n else (np.zeros(0, np.int64), [])
        if len(uniq) == 1:
            groups = [np.arange(n)]  # one width: no per-length selection
        else:
            groups = [
                np.flatnonzero(lengths == ln) for ln, c in zip(uniq, counts, strict=True) if c >= _MIN_GROUP
            ]
        for sel in groups:
            length = int(lengths[sel[0]])
            if length < 10 or len(sel) < _MIN_GROUP:
                continue
            todo = sel
            for _ in range(_MAX_LAYOUTS):
                s0 = int(starts[todo[0]])
                tpl = _template(chunk[s0 : s0 + length])
                if tpl is None:
                    break
                ok, all_ids, (ts, ids, dlc, data, idx) = _parse_group(
                    _Rows(arr, starts[todo]), _layout(length, tpl), lut
                )
                fit = todo[ok]
                done[fit] = True
                stats.count_ids(all_ids)
                if len(ts):
                    cols.append((ts, ids, dlc, data, todo[idx]))
                todo = todo[~ok]
                if len(todo) < _MIN_GROUP:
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


def read_candump(
    path: Path, name: str, wanted: np.ndarray | None = None, fast: bool = True
) -> tuple[Frames, ReadStats, list[IngestIssue]]:
    """Read a whole ``candump -L`` file (plain or gzip). Never raises on content: problems become issues.

    ``name`` is the file's name relative to the vehicle folder (used in messages).
    """
    stats = ReadStats()
    parts: list[Frames] = []
    issues: list[IngestIssue] = []
    try:
        parts = list(iter_candump(path, stats, wanted, fast=fast))
    except OSError as exc:
        issues.append(IngestIssue(name, None, "error", f"cannot read the file ({exc})"))
    frames = Frames.concat(parts) if parts else Frames.empty()
    frames.files = [name]
    issues.extend(candump_issues(name, stats))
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
