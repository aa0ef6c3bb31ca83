"""NMEA 0183 side file: ``$GPRMC`` and ``$GPGGA`` once a second, valid XOR checksums.

Fixed-width fields (zero-padded numbers are valid NMEA) let a whole day be formatted as uint8
matrices with numpy, checksum included, instead of one Python f-string per sentence. Seconds without
a fix get void sentences (RMC status V, GGA quality 0, empty position fields).
"""

from __future__ import annotations

import numpy as np

from pipelines.simulate.frames import HEX, ascii_digits
from pipelines.simulate.samples import Samples


def _const(s: str, n: int) -> np.ndarray:
    return np.broadcast_to(np.frombuffer(s.encode(), dtype=np.uint8), (n, len(s)))


def _fixed(x: np.ndarray, int_width: int, dec: int) -> np.ndarray:
    """Non-negative numbers as ``int_width`` digits, a point and ``dec`` decimals."""
    scaled = np.round(np.abs(x) * 10**dec).astype(np.int64)
    return np.hstack(
        [ascii_digits(scaled // 10**dec, int_width), _const(".", x.size), ascii_digits(scaled % 10**dec, dec)]
    )


def _time_fields(sec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """hhmmss.00 and ddmmyy of UTC epoch seconds."""
    day = sec // 86400
    sod = sec % 86400
    hhmmss = (sod // 3600) * 10000 + (sod % 3600 // 60) * 100 + sod % 60
    t = np.hstack([ascii_digits(hhmmss, 6), _const(".00", sec.size)])
    dates = day.astype("datetime64[D]")
    y = dates.astype("datetime64[Y]").astype(np.int64) + 1970
    m = dates.astype("datetime64[M]").astype(np.int64) % 12 + 1
    dd = (dates - dates.astype("datetime64[M]")).astype(np.int64) + 1
    return t, ascii_digits(dd * 10000 + m * 100 + y % 100, 6)


def _latlon(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ddmm.mmmm and dddmm.mmmm (northern, eastern hemisphere: Brussels)."""

    def field(x: np.ndarray, deg_width: int) -> np.ndarray:
        x = np.abs(x)
        deg = np.floor(x).astype(np.int64)
        minutes = np.round((x - deg) * 60.0 * 10000).astype(np.int64)
        carry = minutes >= 600000
        deg, minutes = deg + carry, np.where(carry, minutes - 600000, minutes)
        return np.hstack(
            [
                ascii_digits(deg, deg_width),
                ascii_digits(minutes // 10000, 2),
                _const(".", x.size),
                ascii_digits(minutes % 10000, 4),
            ]
        )

    return field(lat, 2), field(lon, 3)


def _finish(body: np.ndarray) -> np.ndarray:
    """Append ``*hh\\r\\n``: XOR of the characters between ``$`` and ``*``."""
    cs = np.bitwise_xor.reduce(body[:, 1:], axis=1)
    n = body.shape[0]
    return np.hstack([body, _const("*", n), HEX[cs >> 4][:, None], HEX[cs & 0xF][:, None], _const("\r\n", n)])


def sentences(rows: Samples) -> list[tuple[np.ndarray, np.ndarray]]:
    """Groups of fixed-width sentences (sort key, (N, width) bytes); key = 2·sec + (0 RMC, 1 GGA)."""
    sec, fix = rows["sec"], rows["gps_fix"]
    groups = []
    for valid in (True, False):
        sel = fix if valid else ~fix
        if not sel.any():
            continue
        s = sec[sel]
        n = s.size
        t, dmy = _time_fields(s)
        if valid:
            lat, lon = _latlon(rows["gps_lat"][sel], rows["gps_lon"][sel])
            sog = _fixed(np.minimum(rows["gps_sog_kn"][sel], 999.9), 3, 1)
            course = _fixed(rows["gps_course"][sel], 3, 1)
            rmc = np.hstack(
                [
                    _const("$GPRMC,", n),
                    t,
                    _const(",A,", n),
                    lat,
                    _const(",N,", n),
                    lon,
                    _const(",E,", n),
                    sog,
                    _const(",", n),
                    course,
                    _const(",", n),
                    dmy,
                    _const(",,,A", n),
                ]
            )
            alt = np.clip(rows["gps_alt"][sel], -999.0, 9999.0)
            alt_f = _fixed(alt, 4, 1)
            alt_f[:, 0] = np.where(
                alt < 0, ord("-"), alt_f[:, 0]
            )  # |alt| < 1000: the sign takes the lead digit
            sats = ascii_digits(rows["gps_sats"][sel].astype(np.int64), 2)
            hdop = _fixed(rows["gps_hdop"][sel], 1, 1)
            gga = np.hstack(
                [
                    _const("$GPGGA,", n),
                    t,
                    _const(",", n),
                    lat,
                    _const(",N,", n),
                    lon,
                    _const(",E,1,", n),
                    sats,
                    _const(",", n),
                    hdop,
                    _const(",", n),
                    alt_f,
                    _const(",M,46.0,M,,", n),
                ]
            )
        else:
            rmc = np.hstack([_const("$GPRMC,", n), t, _const(",V,,,,,,,", n), dmy, _const(",,,N", n)])
            gga = np.hstack([_const("$GPGGA,", n), t, _const(",,,,,0,00,,,M,,M,,", n)])
        groups.append((2 * s, _finish(rmc)))
        groups.append((2 * s + 1, _finish(gga)))
    return groups


def lines(groups: list[tuple[np.ndarray, np.ndarray]]) -> list[bytes]:
    """Sentences of all groups as bytes lines, in time order."""
    keys = np.concatenate([k for k, _ in groups]) if groups else np.zeros(0, np.int64)
    objs: list[bytes] = []
    for _, arr in groups:
        objs += np.ascontiguousarray(arr).view(f"S{arr.shape[1]}").ravel().tolist()
    order = np.argsort(keys, kind="stable")
    return [objs[i] for i in order]
