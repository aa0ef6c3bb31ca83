"""The SWAR kernel of the candump -L parse: lines of one width checked and read as 64-bit words.

Each line is read as a handful of little-endian uint64 words instead of byte by byte. Lines of
equal length are checked against the layout of the group's first line (a fixed-width template):
every 8-byte word is validated with SWAR bit tricks (digits, hex digits, literal separators, a
non-blank interface name) in a few uint64 operations over all lines at once, then timestamps, ids
and payloads are read from words that end on each field's last character. Only frames whose id is
wanted get their timestamp and payload decoded.

Pure numpy over byte arrays: no files, no statistics, no frames (``candump.py`` does those and
sends whatever does not fit a layout through its per-line regex).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

MIN_GROUP = 32  # below this many lines of one length the regex path is as fast
MAX_LAYOUTS = 4  # layouts tried per line length before the rest goes to the regex
_TEMPLATE_RE = re.compile(rb"^\((\d+)\.(\d+)\) (\S+) ([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#([0-9A-Fa-f]{0,16})$")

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


# ------------------------------------------------------------------------------ fixed-width layout
@dataclass(frozen=True)
class Layout:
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


def template(line: bytes) -> tuple[int, int, int, int, int] | None:
    """Positions (dot, close paren, iface end, hash, data end) of a plain 11/29-bit data frame line."""
    m = _TEMPLATE_RE.match(line)
    if not m or len(m.group(5)) % 2:
        return None
    return m.end(1), m.end(2), m.end(3), m.end(4), m.end(5)


@lru_cache(maxsize=64)
def layout(length: int, tpl: tuple[int, int, int, int, int]) -> Layout:
    """The word checks of lines ``length`` bytes long with the field positions ``tpl`` (of :func:`template`)."""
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
    return Layout(length, dot, close, iface_end, hsh, end, tuple(checks))


class Rows:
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

    def subset(self, keep: np.ndarray) -> Rows:
        """The same words for a subset of the lines."""
        return Rows(self.pad, self.starts[keep])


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


def _digits_at(rows: Rows, start: int, k: int) -> np.ndarray:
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


def _number(rows: Rows, start: int, end: int) -> np.ndarray:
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


def _hex_id(rows: Rows, start: int, end: int) -> np.ndarray:
    """The hex id field ``[start, end)`` (3 or 8 digits) as uint32."""
    k = end - start
    nib = _nibbles(rows.word(end - 8))
    out = np.zeros(len(rows.starts), dtype=np.uint64)
    for j in range(k):  # byte 8-k+j holds digit j (most significant first)
        out |= ((nib >> _U64(8 * (8 - k + j))) & _U64(0xF)) << _U64(4 * (k - 1 - j))
    return out.astype(np.uint32)


def _payload(rows: Rows, start: int, end: int) -> np.ndarray:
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


def parse_group(
    rows: Rows, lay: Layout, lut: np.ndarray | None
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
    if lut is not None:
        keep = np.flatnonzero(lut[np.minimum(can_id, len(lut) - 1)])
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


def wanted_lut(wanted: np.ndarray | None) -> np.ndarray | None:
    """Boolean table over 12-bit ids (3 hex digits); the last entry stands for every larger id."""
    if wanted is None:
        return None
    lut = np.zeros(4097, dtype=bool)
    small = wanted[wanted < 4096]
    lut[small] = True
    if (wanted >= 4096).any():
        lut[4096] = True  # extended ids: decided after the table by an exact isin
    return lut
