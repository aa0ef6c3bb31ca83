"""The compiled kernel of the NMEA read: lines, checksums and the fields the reader uses, one pass.

``nmea.read_nmea`` took about 40 ms per day's side file, most of it fixed costs around the data: a
(lines x 128) byte matrix for the checksums, one Python string per line, then a dozen polars string
expressions (each a query of its own). Dating the two-year default's 580 side files for the index
(every upload is read whole to find its span) was 92 % of the index's time. This kernel walks the
bytes once: each line's status (blank, sentence, bad checksum, garbage: the numpy reference's rules)
and, for checksum-valid RMC and GGA sentences, the fields the reader uses, parsed to numbers.

A field is parsed only in its canonical form (``-?digits(.digits)?``, at most 15 digits, a 6-digit
``hhmmss`` time of day, a 6-digit ``ddmmyy`` calendar date, ``A``, ``S``/``W``); then the value is
exactly what polars' ``cast(..., strict=False)`` gives: an integer mantissa of at most 15 digits and a
power of ten up to 1e15 are exact doubles, and their quotient is correctly rounded, as a correct
decimal parse is. An empty or missing field is null. Any other spelling in a used field stops the
kernel (it returns the line): the caller then parses the fields with polars' string expressions, the
reference, so an odd file costs time, never a different value.

Pure numpy in and out (compiled with numba like ``candump_scan.py``, on first use).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np

MAX_LINE = 128  # a sentence is at most 82 characters: a longer line is no sentence
MAX_DIGITS = 15  # mantissas below 10**15 < 2**53 are exact doubles
_POW10 = np.array([10.0**k for k in range(MAX_DIGITS + 1)])
HEXV = np.full(256, 255, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    HEXV[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    HEXV[_c] = 10 + _i
HEXV.flags.writeable = False

# line status
BLANK, GOOD, BAD_CHECKSUM, GARBAGE = 0, 1, 2, 3
# kinds of good lines
OTHER, RMC, GGA = 0, 1, 2
# parse outcome of one field
NULL, OK, ODD = 0, 1, 2
# column index of each value in the kernel's float and integer outputs
F_TOD, F_LAT, F_LON, F_SOG, F_ALT = range(5)
I_VALID, I_LAT_NEG, I_LON_NEG, I_DATE, I_QUALITY = range(5)
_N_FIELDS = 10  # fields 0..9 hold everything the reader uses
_DAYS_BEFORE_MONTH = np.array([0, 31, 59, 90, 120, 151, 181, 212, 243, 273, 304, 334], np.int64)
_DAYS_IN_MONTH = np.array([31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31], np.int64)


def _number_source(buf, a, b, pow10):  # pragma: no cover - compiled
    """(outcome, value) of ``buf[a:b]`` as ``-?digits(.digits)?``."""
    if a >= b:
        return 0, 0.0
    neg = buf[a] == 45  # "-"
    i = a + 1 if neg else a
    mant = 0
    nd = 0
    nf = 0
    seen_dot = False
    while i < b:
        c = buf[i]
        if 48 <= c <= 57:
            mant = mant * 10 + (c - 48)
            nd += 1
            if seen_dot:
                nf += 1
        elif c == 46 and not seen_dot:
            seen_dot = True
            if nd == 0:
                return 2, 0.0  # ".5": left to polars
        else:
            return 2, 0.0
        i += 1
    if nd == 0 or nd > 15 or (seen_dot and nf == 0):
        return 2, 0.0
    v = mant / pow10[nf]
    return 1, -v if neg else v


def _integer_source(buf, a, b):  # pragma: no cover - compiled
    """(outcome, value) of ``buf[a:b]`` as ``-?digits``."""
    if a >= b:
        return 0, 0
    neg = buf[a] == 45
    i = a + 1 if neg else a
    v = 0
    nd = 0
    while i < b:
        c = buf[i]
        if not 48 <= c <= 57:
            return 2, 0
        v = v * 10 + (c - 48)
        nd += 1
        i += 1
    if nd == 0 or nd > 15:
        return 2, 0
    return 1, -v if neg else v


def _digits2_source(buf, a):  # pragma: no cover - compiled
    """The two digits at ``a`` as a number, -1 if either is no digit."""
    c0 = buf[a]
    c1 = buf[a + 1]
    if not (48 <= c0 <= 57 and 48 <= c1 <= 57):
        return -1
    return (c0 - 48) * 10 + (c1 - 48)


# The names the kernel calls its helpers by: the Python sources until _kernel binds them compiled.
_number, _integer, _digits2 = _number_source, _integer_source, _digits2_source


def _scan_source(  # pragma: no cover - compiled
    buf, hexv, pow10, dbm, dim, status, line_of, kind, fval, ival, inull
):
    """Walk ``buf`` (whole lines, ending in a newline). Per line ``status``; per good RMC/GGA line
    (in order) its line index, kind, float values (NaN: null) and integer values (``inull``: null).
    Returns (lines, good RMC/GGA lines, first line whose fields need polars, or -1)."""
    n = len(buf)
    pos = 0
    k = 0
    m = 0
    fs = np.zeros(_N_FIELDS, np.int64)
    fe = np.zeros(_N_FIELDS, np.int64)
    while pos < n:
        e = pos
        while buf[e] != 10:
            e += 1
        nxt = e + 1
        if e > pos and buf[e - 1] == 13:  # a CR before the newline is no part of the line
            e -= 1
        length = e - pos
        if length == 0:
            status[k] = 0
        elif buf[pos] != 36 or length > 128:  # "$"
            status[k] = 3
        else:
            star = -1
            x = 0
            for i in range(pos + 1, e):
                if buf[i] == 42:  # "*"
                    star = i
                    break
                x ^= buf[i]
            ok = star >= 0 and star + 3 <= e
            if ok:
                hi = hexv[buf[star + 1]]
                lo = hexv[buf[star + 2]]
                ok = hi < 16 and lo < 16 and hi * 16 + lo == x
            if not ok:
                status[k] = 2
            else:
                status[k] = 1
                # the body (before the first "*") split at commas: fields 0..9
                nf = 0
                fs[0] = pos
                for i in range(pos, star):
                    if buf[i] == 44:  # ","
                        if nf < _N_FIELDS:
                            fe[nf] = i
                        nf += 1
                        if nf < _N_FIELDS:
                            fs[nf] = i + 1
                if nf < _N_FIELDS:
                    fe[nf] = star
                nf += 1  # fields in the body
                t = 0
                if fe[0] - fs[0] == 6:
                    c3, c4, c5 = buf[fs[0] + 3], buf[fs[0] + 4], buf[fs[0] + 5]
                    if c3 == 82 and c4 == 77 and c5 == 67:  # RMC
                        t = 1
                    elif c3 == 71 and c4 == 71 and c5 == 65:  # GGA
                        t = 2
                if t:
                    for j in range(5):
                        fval[m, j] = np.nan
                        ival[m, j] = 0
                        inull[m, j] = True
                    # the time of day, field 1: hhmmss(.ss)
                    if nf > 1 and fe[1] > fs[1]:
                        a, b = fs[1], fe[1]
                        if b - a < 6:
                            return k + 1, m, k
                        hh = _digits2(buf, a)
                        mm = _digits2(buf, a + 2)
                        oc, sec = _number(buf, a + 4, b, pow10)
                        if hh < 0 or mm < 0 or oc != 1 or buf[a + 4] == 45:
                            return k + 1, m, k
                        fval[m, 0] = float(hh * 3600 + mm * 60) + sec
                    if t == 1:
                        # RMC: 2 status, 3/4 lat, 5/6 lon, 7 speed (knots), 9 date
                        if nf > 2:
                            inull[m, 0] = False
                            ival[m, 0] = 1 if (fe[2] - fs[2] == 1 and buf[fs[2]] == 65) else 0
                        numbers = ((1, 3), (2, 5), (3, 7))
                        hemis = ((1, 4), (2, 6))
                    else:
                        # GGA: 2/3 lat, 4/5 lon, 6 fix quality, 9 altitude
                        numbers = ((1, 2), (2, 4), (4, 9))
                        hemis = ((1, 3), (2, 5))
                    for col, f in numbers:
                        if nf > f:
                            oc, v = _number(buf, fs[f], fe[f], pow10)
                            if oc == 2:
                                return k + 1, m, k
                            if oc == 1:
                                fval[m, col] = v
                    for col, f in hemis:
                        inull[m, col] = False
                        if nf > f and fe[f] - fs[f] == 1 and (buf[fs[f]] == 83 or buf[fs[f]] == 87):
                            ival[m, col] = 1  # "S" or "W"
                    if t == 1 and nf > 9 and fe[9] > fs[9]:
                        a = fs[9]
                        if fe[9] - a != 6:
                            return k + 1, m, k
                        dd = _digits2(buf, a)
                        mo = _digits2(buf, a + 2)
                        yy = _digits2(buf, a + 4)
                        if dd < 0 or mo < 0 or yy < 0 or not 1 <= mo <= 12:
                            return k + 1, m, k
                        y = 2000 + yy
                        leap = (y % 4 == 0 and y % 100 != 0) or y % 400 == 0
                        last_day = dim[mo - 1] + (1 if leap and mo == 2 else 0)
                        if not 1 <= dd <= last_day:
                            return k + 1, m, k
                        yp = y - 1
                        days = 365 * yp + yp // 4 - yp // 100 + yp // 400 - 719162  # 1970-01-01
                        days += dbm[mo - 1] + (1 if leap and mo > 2 else 0) + dd - 1
                        ival[m, 3] = days
                        inull[m, 3] = False
                    if t == 2 and nf > 6:
                        oc, q = _integer(buf, fs[6], fe[6])
                        if oc == 2:
                            return k + 1, m, k
                        if oc == 1:
                            ival[m, 4] = q
                            inull[m, 4] = False
                    line_of[m] = k
                    kind[m] = t
                    m += 1
        pos = nxt
        k += 1
    return k, m, -1


@lru_cache(maxsize=1)
def _kernel() -> Callable[..., tuple[int, int, int]]:
    """:func:`_scan_source` compiled (numba imported here, on first use, as ``candump_scan`` does);
    its helpers are compiled first and bound to the names the kernel calls them by."""
    import numba

    jit = numba.njit(cache=True, nogil=True, boundscheck=False)
    g = globals()
    g["_number"], g["_integer"], g["_digits2"] = (
        jit(_number_source),
        jit(_integer_source),
        jit(_digits2_source),
    )
    return jit(_scan_source)


def scan(
    buf: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """Scan whole lines (``buf`` uint8, empty or ending in a newline).

    Returns (status per line, then per good RMC/GGA line: line index, kind, float values (tod, lat,
    lon, sog, alt; NaN is null), integer values (valid, lat is S/W, lon is S/W, date as days since
    1970, fix quality), their null mask; and the first line whose fields only polars can read, or -1
    (the per-line arrays then stop there: the caller reads the file with the reference instead).
    """
    n_lines = int(np.count_nonzero(buf == 10))
    status = np.zeros(n_lines, np.uint8)
    line_of = np.empty(n_lines, np.int64)
    kind = np.empty(n_lines, np.uint8)
    fval = np.empty((n_lines, 5), np.float64)
    ival = np.empty((n_lines, 5), np.int64)
    inull = np.empty((n_lines, 5), np.bool_)
    if n_lines == 0:
        return status, line_of, kind, fval, ival, inull, -1
    last = int(np.flatnonzero(buf == 10)[-1]) if buf[-1] != 10 else len(buf) - 1
    _, m, odd = _kernel()(
        buf[: last + 1], HEXV, _POW10, _DAYS_BEFORE_MONTH, _DAYS_IN_MONTH, status, line_of, kind, fval,
        ival, inull,
    )  # fmt: skip
    return status, line_of[:m], kind[:m], fval[:m], ival[:m], inull[:m], int(odd)
