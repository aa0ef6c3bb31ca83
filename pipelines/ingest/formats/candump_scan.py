"""The compiled kernel of the candump -L parse: one pass over a chunk's bytes, any mix of lines.

The SWAR kernel this replaces read lines of one width at a time against the first line's layout,
so its speed depended on the log: a logger with several interfaces, 29-bit ids or payloads of
other lengths gives a dozen widths interleaved, and every extra width cost a gather, a sort and
often the regex. This kernel walks the bytes once, line by line, whatever their width: it accepts
exactly the canonical line ``(<digits>.<digits>) <iface> <1-8 hex>#<0-16 hex, even>\\n`` and hands
every other line (blanks, remote and FD frames, garbage, CR line ends) back by position to the
per-line regex in ``candump.py``, so the accepted set is a subset of what the regex accepts and
both give the same values. Compiled with numba (``cache=True``: compiled once per machine, then
loaded) and without the GIL, so the inflate thread runs beside it on the other core.

Pure numpy in and out: no files, no statistics objects, no frames.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import lru_cache

import numpy as np

MAX_SEC_DIGITS = 12  # more is no epoch in µs that fits int64: the regex path decides
# Extended (29-bit) ids are counted in a small open-addressing table in the kernel: a log has a few
# dozen of them at most, and sorting one id per frame per chunk (np.unique) cost a tenth of the read.
# Ids beyond half the table's slots are listed one per frame instead (counted by np.unique).
EXT_SLOTS = 1024
_EXT_MAX_KEYS = EXT_SLOTS // 2
# Lines left to the regex, per byte of chunk: a chunk with more (mostly blank lines) is all regex
SLOW_PER_BYTE = 1 / 8
_CACHED_MAX_BYTES = 64 << 20  # scratch arrays are kept per thread up to chunks of this size
_HEXVAL = np.full(256, -1, np.int8)
_HEXVAL[np.frombuffer(b"0123456789", np.uint8)] = np.arange(10)
_HEXVAL[np.frombuffer(b"ABCDEF", np.uint8)] = np.arange(10, 16)
_HEXVAL[np.frombuffer(b"abcdef", np.uint8)] = np.arange(10, 16)


@lru_cache(maxsize=1)
def _kernel() -> Callable[..., tuple[int, int, int, int]]:
    """:func:`_scan_source` compiled (loaded from numba's cache once compiled on this machine).

    numba is imported here, when a process first scans: importing it with this module put it (about
    50 MiB, LLVM) in every process that imports the ingest code, the run's own and the fork server
    whose children compute the warehouse's passes, where nothing scans.
    """
    import numba

    return numba.njit(cache=True, nogil=True, boundscheck=False)(_scan_source)


def _scan_source(  # pragma: no cover - compiled
    buf, hexval, lut, ts, ids, dlc, data, line, counts, ext_keys, ext_counts, ext, slow
):
    n = len(buf)
    pos = 0
    k = 0  # line number in the chunk (0-based)
    n_out = 0
    n_ext = 0
    n_slow = 0
    n_keys = 0
    mask = len(ext_keys) - 1
    while pos < n:
        i = pos
        ok = buf[i] == 40  # "("
        sec = 0
        frac = 0
        cid = 0
        nb = 0
        if ok:
            i += 1
            nd = 0
            while 48 <= buf[i] <= 57:
                sec = sec * 10 + (buf[i] - 48)
                nd += 1
                i += 1
            ok = 0 < nd <= MAX_SEC_DIGITS and buf[i] == 46  # "."
        if ok:
            i += 1
            nf = 0
            while 48 <= buf[i] <= 57:
                if nf < 6:
                    frac = frac * 10 + (buf[i] - 48)
                nf += 1
                i += 1
            ok = nf > 0 and buf[i] == 41 and buf[i + 1] == 32  # ") "
            while nf < 6:
                frac *= 10
                nf += 1
        if ok:
            i += 2
            s = i
            while buf[i] > 32:  # the interface: any bytes but blanks and control characters
                i += 1
            ok = i > s and buf[i] == 32
        if ok:
            i += 1
            nh = 0
            while hexval[buf[i]] >= 0:
                cid = (cid << 4) | hexval[buf[i]]
                nh += 1
                i += 1
            ok = 0 < nh <= 8 and buf[i] == 35  # "#"
        if ok:
            i += 1
            # the payload is decoded as it is validated, into the next output row (kept only if the
            # line is canonical and its id wanted): each hex digit is read once
            while nb < 9:
                hi = hexval[buf[i]]
                if hi < 0:
                    break
                lo = hexval[buf[i + 1]]  # buf[i] is no newline, so the chunk goes on
                if lo < 0:
                    break
                if nb < 8:
                    data[n_out, nb] = (hi << 4) | lo
                nb += 1
                i += 2
            ok = nb <= 8 and buf[i] == 10
            if ok:
                if cid < 4096:
                    counts[cid] += 1
                    want = lut[cid]
                else:
                    h = (cid ^ (cid >> 10) ^ (cid >> 20)) & mask
                    while True:
                        if ext_keys[h] == cid:
                            ext_counts[h] += 1
                            break
                        if ext_keys[h] == 0:  # 0 is no extended id: an empty slot
                            if n_keys < _EXT_MAX_KEYS:
                                ext_keys[h] = cid
                                ext_counts[h] = 1
                                n_keys += 1
                            else:
                                ext[n_ext] = cid
                                n_ext += 1
                            break
                        h = (h + 1) & mask
                    want = lut[4096]
                if want:
                    ts[n_out] = sec * 1_000_000 + frac
                    ids[n_out] = cid
                    dlc[n_out] = nb
                    for b in range(nb, 8):
                        data[n_out, b] = 0
                    line[n_out] = k
                    n_out += 1
        while buf[i] != 10:  # to the line's end (it ends the chunk at the latest)
            i += 1
        if not ok:
            if n_slow == len(slow):
                return -1, 0, 0, 0  # too many lines for the regex list: the caller reads it all by regex
            slow[n_slow, 0] = pos
            slow[n_slow, 1] = i
            slow[n_slow, 2] = k
            n_slow += 1
        pos = i + 1
        k += 1
    return k, n_out, n_ext, n_slow


class _Scratch:
    """The kernel's output arrays for chunks of up to ``n`` bytes, reused chunk after chunk.

    Fresh arrays per chunk (about 40 bytes of capacity per byte of text) were allocated, faulted in
    and freed for every MiB read; the frames are copied out of these instead (a few per cent of it).
    """

    def __init__(self, n: int) -> None:
        cap = n // 11 + 1  # the shortest canonical line, "(1.1) a 1#\n", is 11 bytes
        self.n = n
        self.ts = np.empty(cap, np.int64)
        self.ids = np.empty(cap, np.uint32)
        self.dlc = np.empty(cap, np.uint8)
        self.data = np.empty((cap, 8), np.uint8)
        self.line = np.empty(cap, np.int64)
        self.counts = np.zeros(4096, np.int64)
        self.ext_keys = np.zeros(EXT_SLOTS, np.uint32)
        self.ext_counts = np.zeros(EXT_SLOTS, np.int64)
        self.ext = np.empty(cap, np.uint32)
        self.slow = np.empty((int(n * SLOW_PER_BYTE) + 16, 3), np.int64)


_LOCAL = threading.local()  # one scratch per thread: scans in two threads never share arrays


def _scratch(n: int) -> _Scratch:
    if n > _CACHED_MAX_BYTES:
        return _Scratch(n)
    s = getattr(_LOCAL, "scratch", None)
    if s is None or s.n < n:
        s = _LOCAL.scratch = _Scratch(max(n, 1 << 20))
    return s


def scan(
    buf: np.ndarray, lut: np.ndarray
) -> tuple[int, tuple[np.ndarray, ...], np.ndarray, dict[int, int], np.ndarray] | None:
    """Parse a chunk of whole lines (``buf`` uint8, ending in a newline).

    ``lut``: 4097 booleans, the wanted 11-bit ids and, at 4096, whether extended ids are wanted.
    Returns (lines, (ts_us, can_id, dlc, data, line index) of the wanted frames, the 4096 counts of
    every accepted frame's 11-bit id, the accepted extended ids' counts, (start, end, line index) of
    each line left to the regex); None when more than :data:`SLOW_PER_BYTE` lines per byte are left
    to the regex (the caller parses that chunk with the regex alone).
    """
    s = _scratch(len(buf))
    try:
        lines, n_out, n_ext, n_slow = _kernel()(
            buf, _HEXVAL, lut, s.ts, s.ids, s.dlc, s.data, s.line, s.counts, s.ext_keys, s.ext_counts,
            s.ext, s.slow,
        )  # fmt: skip
        if lines < 0:
            return None
        cols = (s.ts[:n_out].copy(), s.ids[:n_out].copy(), s.dlc[:n_out].copy(), s.data[:n_out].copy(),
                s.line[:n_out].copy())  # fmt: skip
        counts = s.counts.copy()
        used = np.flatnonzero(s.ext_keys)
        ext = dict(zip(s.ext_keys[used].tolist(), s.ext_counts[used].tolist(), strict=True))
        for cid, c in zip(*np.unique(s.ext[:n_ext], return_counts=True), strict=True):
            ext[int(cid)] = ext.get(int(cid), 0) + int(c)
        return lines, cols, counts, ext, s.slow[:n_slow].copy()
    finally:  # the next chunk starts from empty tables
        s.counts[:] = 0
        s.ext_keys[:] = 0
        s.ext_counts[:] = 0


def load() -> None:
    """Load the compiled kernel now (compile it, the first time on a machine), for the one signature
    the reads call it with: read-only text and a read-only table of wanted ids."""
    scan(np.frombuffer(b"(1.1) a 1#\n", np.uint8), wanted_lut(None))


def wanted_lut(wanted: np.ndarray | None) -> np.ndarray:
    """Boolean table over 11-bit ids (3 hex digits); the last entry stands for every larger id."""
    return _lut(None if wanted is None else np.asarray(wanted, np.uint32).tobytes())


@lru_cache(maxsize=16)
def _lut(wanted: bytes | None) -> np.ndarray:
    lut = np.zeros(4097, dtype=bool)
    if wanted is None:
        lut[:] = True
    else:
        ids = np.frombuffer(wanted, np.uint32)
        lut[ids[ids < 4096]] = True
        lut[4096] = bool((ids >= 4096).any())  # extended ids: decided after the table by an exact isin
    lut.flags.writeable = False  # the kernel is compiled for read-only tables (one signature)
    return lut
