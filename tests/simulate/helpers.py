"""Small readers for the simulator's output, written independently of the simulator's encoders."""

from __future__ import annotations

import gzip
import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import polars as pl

from pipelines.can.crc import crc8

LINE = re.compile(rb"^\((\d{10})\.(\d{6})\) can0 ([0-9A-F]{3})#([0-9A-F]{16})$")
BREAK_GAP_S = 600  # the documented trip rule (docs/simulator.md)


def read_candump(path: Path) -> tuple[list[tuple[float, int, bytes]], list[bytes]]:
    """(frames, unparseable lines) of one gzip candump -L file."""
    raw = path.read_bytes()
    text = gzip.decompress(raw) if raw else b""
    frames, bad = [], []
    for line in text.split(b"\n"):
        if not line:
            continue
        m = LINE.match(line)
        if m is None:
            bad.append(line)
            continue
        frames.append((int(m[1]) + int(m[2]) / 1e6, int(m[3], 16), bytes.fromhex(m[4].decode())))
    return frames, bad


def nmea_ok(line: bytes) -> bool:
    """Whether an NMEA sentence carries a correct XOR checksum."""
    m = re.match(rb"^\$([^*]*)\*([0-9A-F]{2})\r?$", line)
    if m is None:
        return False
    cs = 0
    for b in m[1]:
        cs ^= b
    return cs == int(m[2], 16)


def rmc_second(line: bytes) -> int | None:
    """UTC epoch second of an ``$GPRMC`` sentence (time and date fields), None for other lines."""
    p = line.split(b",")
    if not line.startswith(b"$GPRMC") or len(p) < 10 or len(p[1]) < 6 or len(p[9]) != 6:
        return None
    t, d = p[1].decode(), p[9].decode()
    day = datetime(2000 + int(d[4:6]), int(d[2:4]), int(d[0:2]), tzinfo=UTC)
    return int(day.timestamp()) + int(t[0:2]) * 3600 + int(t[2:4]) * 60 + int(t[4:6])


def telemetry_1hz(folder: Path) -> pl.DataFrame:
    """Per-second speed, current (+ = discharge), voltage, charge limit from all logs of a vehicle.

    Decoded by hand from leaf-can.md (not with the simulator's code), first frame of each second;
    frames with a bad CRC and 0x1DB frames with a stuck counter are dropped, as a pipeline would.
    """
    rows: dict[int, dict[str, float]] = {}
    counter = None
    for f in sorted(folder.glob("*.log.gz")):
        frames, _ = read_candump(f)
        for ts, cid, d in frames:
            if cid in (0x1DB, 0x1DC, 0x55B) and crc8(d[:7]) != d[7]:
                continue  # corrupt frame
            if cid == 0x1DB:
                stuck, counter = (d[6] & 3) == counter, d[6] & 3
                if stuck:
                    continue  # frozen data: the counter must change from frame to frame
            r = rows.setdefault(int(ts), {})
            if cid == 0x1DB and "current_a" not in r:
                raw = (d[0] << 3) | (d[1] >> 5)
                raw = raw - 2048 if raw & 0x400 else raw
                r["current_a"] = -0.5 * raw
                r["voltage_v"] = 0.5 * ((d[2] << 2) | (d[3] >> 6))
            elif cid == 0x284 and "speed_kmh" not in r:
                r["speed_kmh"] = 0.01 * ((d[4] << 8) | d[5])
            elif cid == 0x1DC and "charge_lim_kw" not in r:
                r["charge_lim_kw"] = 0.25 * (((d[1] & 0x3F) << 4) | (d[2] >> 4))
    df = pl.DataFrame([{"ts": k, **v} for k, v in sorted(rows.items())], infer_schema_length=None)
    return df.with_columns(power_w=pl.col("voltage_v") * pl.col("current_a"))


def detect_trips(tel: pl.DataFrame) -> list[tuple[int, int]]:
    """The documented rule: break at gaps > 600 s and at charging; a session with moving seconds is a
    trip, from its first to its last car-on second (moving or pack current flowing, not charging)."""
    ts = tel["ts"].to_numpy()
    v = tel["speed_kmh"].fill_null(0.0).to_numpy()
    cur = tel["current_a"].fill_null(0.0).to_numpy()
    charging = (v == 0) & (cur < 0)
    brk = np.concatenate([[True], np.diff(ts) > BREAK_GAP_S]) | charging
    seg = np.cumsum(brk)
    out = []
    for s in np.unique(seg):
        idx = np.flatnonzero((seg == s) & ((v > 0) | (np.abs(cur) >= 0.5)) & ~charging)
        if np.any((seg == s) & (v > 0) & ~charging):
            out.append((int(ts[idx[0]]), int(ts[idx[-1]])))
    return out
