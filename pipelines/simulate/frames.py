"""EV-CAN frames of the logged seconds, encoded exactly as in leaf-can.md, and candump -L lines.

Every message is 8 bytes. Layouts (big-endian signals by their MSB start bit):

- 0x1DB battery: current s11 in d0 and d1>>5 (0.5 A, **+ = into the pack**), voltage u10 in d2 and
  d3>>6 (0.5 V), rolling counter in d6&3, CRC-8 (poly 0x85) of d0..d6 in d7.
- 0x1DC limits: discharge u10 in d0, d1>>6; charge u10 in d1&0x3F, d2>>4 (0.25 kW); CRC in d7.
  0x3FF discharge limit in the first frame after wake-up.
- 0x55B SOC u10 in d0, d1>>6 (0.1 %); CRC in d7.
- 0x5BC GIDs u10 in d0, d1>>6 (1023 in the first frame after wake-up); SOH in d4>>1.
- 0x54C ambient in d6 (0.5 °C, -40); climate on (d1>>2)&1, rear defrost (d1>>1)&1, A/C (d1>>3)&1.
- 0x54F heater power estimate in d5&0x3F (250 W per bit).
- 0x284 vehicle speed u16 in d4, d5 (0.01 km/h).

Rates: ``full`` writes every frame at its bus rate (0x1DB/0x1DC 100 Hz, 0x284 50 Hz, 0x55B/0x54C/
0x54F 10 Hz, 0x5BC 2 Hz), values interpolated between the 1 Hz states (each state is the mean of its
second, placed at its middle); ``1hz`` records each message once a second, as the paper's logger did.
All of it is vectorised: no Python loop per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipelines.can.crc import crc8_rows
from pipelines.simulate.samples import Samples

RATE_HZ = {0x1DB: 100, 0x1DC: 100, 0x284: 50, 0x55B: 10, 0x54C: 10, 0x54F: 10, 0x5BC: 2}
# Phase of each message within its period (s): distinct so frames of a second keep a stable order.
PHASE_S = {
    0x1DB: 0.0021,
    0x1DC: 0.0043,
    0x284: 0.0067,
    0x55B: 0.031,
    0x54C: 0.052,
    0x54F: 0.074,
    0x5BC: 0.113,
}
CRC_IDS = (0x1DB, 0x1DC, 0x55B)
LINE_BYTES = 46  # "(1357045200.123456) can0 1DB#AABBCCDDEEFF0011\n"
HEX = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)


@dataclass
class Frames:
    """A column store of frames in file order."""

    ts_us: np.ndarray  # int64 epoch microseconds
    can_id: np.ndarray  # uint16
    data: np.ndarray  # (N, 8) uint8

    def __len__(self) -> int:
        return int(self.ts_us.size)

    def take(self, idx: np.ndarray) -> Frames:
        return Frames(self.ts_us[idx], self.can_id[idx], self.data[idx])


def _u10_hi(raw: np.ndarray, d: np.ndarray, byte: int) -> None:
    """A 10-bit big-endian field starting at bit 7 of ``byte``: d[byte] = raw>>2, d[byte+1] |= (raw&3)<<6."""
    d[:, byte] = (raw >> 2) & 0xFF
    d[:, byte + 1] |= ((raw & 3) << 6).astype(np.uint8)


def encode_1db(current_a: np.ndarray, voltage_v: np.ndarray, counter: np.ndarray) -> np.ndarray:
    """0x1DB payloads; ``current_a`` is + = discharge and is sent with the bus sign (+ = into the pack)."""
    d = np.zeros((current_a.size, 8), dtype=np.uint8)
    raw_i = np.clip(np.round(-current_a / 0.5), -1024, 1023).astype(np.int64) & 0x7FF
    d[:, 0] = raw_i >> 3
    d[:, 1] = (raw_i & 7) << 5
    raw_v = np.clip(np.round(voltage_v / 0.5), 0, 1022).astype(np.int64)
    _u10_hi(raw_v, d, 2)
    d[:, 6] = counter & 3
    d[:, 7] = crc8_rows(d)
    return d


def encode_1dc(discharge_kw: np.ndarray, charge_kw: np.ndarray, startup: np.ndarray) -> np.ndarray:
    """0x1DC payloads (power limits, 0.25 kW); 0x3FF discharge limit at start-up."""
    d = np.zeros((discharge_kw.size, 8), dtype=np.uint8)
    raw_d = np.clip(np.round(discharge_kw / 0.25), 0, 1022).astype(np.int64)
    raw_d = np.where(startup, 0x3FF, raw_d)
    raw_c = np.clip(np.round(charge_kw / 0.25), 0, 1022).astype(np.int64)
    _u10_hi(raw_d, d, 0)
    d[:, 1] |= ((raw_c >> 4) & 0x3F).astype(np.uint8)
    d[:, 2] = (raw_c & 0xF) << 4
    d[:, 7] = crc8_rows(d)
    return d


def encode_55b(soc_pct: np.ndarray) -> np.ndarray:
    """0x55B payloads (SOC, 0.1 %)."""
    d = np.zeros((soc_pct.size, 8), dtype=np.uint8)
    _u10_hi(np.clip(np.round(soc_pct / 0.1), 0, 1000).astype(np.int64), d, 0)
    d[:, 7] = crc8_rows(d)
    return d


def encode_5bc(gids: np.ndarray, soh_pct: np.ndarray, startup: np.ndarray) -> np.ndarray:
    """0x5BC payloads (GIDs, SOH); GIDs 1023 at start-up."""
    d = np.zeros((gids.size, 8), dtype=np.uint8)
    raw = np.where(startup, 1023, np.clip(np.round(gids), 0, 1022)).astype(np.int64)
    _u10_hi(raw, d, 0)
    d[:, 4] = (np.clip(np.round(soh_pct), 0, 127).astype(np.int64) << 1).astype(np.uint8)
    return d


def encode_54c(
    ambient_c: np.ndarray, climate_on: np.ndarray, defrost: np.ndarray, ac: np.ndarray
) -> np.ndarray:
    """0x54C payloads (ambient 0.5 °C offset -40; climate flags in d1)."""
    d = np.zeros((ambient_c.size, 8), dtype=np.uint8)
    d[:, 1] = (
        (climate_on.astype(np.uint8) << 2) | (defrost.astype(np.uint8) << 1) | (ac.astype(np.uint8) << 3)
    )
    d[:, 6] = np.clip(np.round((ambient_c + 40.0) / 0.5), 0, 254).astype(np.uint8)
    return d


def encode_54f(heater_w: np.ndarray) -> np.ndarray:
    """0x54F payloads (heater power estimate, 250 W per bit)."""
    d = np.zeros((heater_w.size, 8), dtype=np.uint8)
    d[:, 5] = np.clip(np.round(heater_w / 250.0), 0, 63).astype(np.uint8)
    return d


def encode_284(speed_kmh: np.ndarray) -> np.ndarray:
    """0x284 payloads (vehicle speed, 0.01 km/h)."""
    d = np.zeros((speed_kmh.size, 8), dtype=np.uint8)
    raw = np.clip(np.round(speed_kmh / 0.01), 0, 65535).astype(np.int64)
    d[:, 4] = raw >> 8
    d[:, 5] = raw & 0xFF
    return d


def _frame_times(
    sec: np.ndarray, can_id: int, rate: str, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Frame timestamps (µs) of one message and the index of the second each belongs to."""
    hz = RATE_HZ[can_id] if rate == "full" else 1
    k = np.arange(hz)
    t_us = (sec[:, None] * 1_000_000 + int(PHASE_S[can_id] * 1e6) + k[None, :] * (1_000_000 // hz)).ravel()
    jitter = rng.integers(-150, 151, t_us.size)
    owner = np.repeat(np.arange(sec.size), hz)
    return t_us + jitter, owner


def build_frames(rows: Samples, rate: str, rng: np.random.Generator, counter0: int = 0) -> Frames:
    """All frames of the given logged seconds (sorted by time)."""
    sec = rows["sec"]
    centre = sec + 0.5
    parts_t, parts_id, parts_d = [], [], []
    for can_id in RATE_HZ:
        t_us, owner = _frame_times(sec, can_id, rate, rng)
        t_s = t_us / 1e6

        def cont(name: str, t_s: np.ndarray = t_s, owner: np.ndarray = owner) -> np.ndarray:
            # continuous signals are interpolated at bus rate; at 1 Hz each frame has its second's state
            return np.interp(t_s, centre, rows[name]) if rate == "full" else rows[name][owner]

        def disc(name: str, owner: np.ndarray = owner) -> np.ndarray:
            return rows[name][owner]

        # Start-up sentinels only in the very first frame of the wake-up second.
        first = np.zeros(owner.size, dtype=bool)
        st_idx = np.flatnonzero(rows["startup"])
        first[np.searchsorted(owner, st_idx)] = True
        if can_id == 0x1DB:
            cur = cont("current_a")
            if rate == "full":
                cur = cur + rng.normal(0.0, 0.4, cur.size)  # inverter ripple, averages out within a second
            d = encode_1db(cur, cont("voltage_v"), (counter0 + np.arange(owner.size)) % 4)
        elif can_id == 0x1DC:
            d = encode_1dc(cont("discharge_lim_kw"), cont("charge_lim_kw"), first)
        elif can_id == 0x55B:
            d = encode_55b(cont("soc_pct"))
        elif can_id == 0x5BC:
            d = encode_5bc(disc("gids"), disc("soh_pct"), first)
        elif can_id == 0x54C:
            d = encode_54c(disc("ambient_c"), disc("hvac_on"), disc("defrost_on"), disc("ac_on"))
        elif can_id == 0x54F:
            d = encode_54f(disc("heater_w"))
        else:
            d = encode_284(cont("speed_kmh"))
        parts_t.append(t_us)
        parts_id.append(np.full(t_us.size, can_id, dtype=np.uint16))
        parts_d.append(d)
    ts = np.concatenate(parts_t)
    order = np.argsort(ts, kind="stable")
    return Frames(ts[order], np.concatenate(parts_id)[order], np.concatenate(parts_d)[order])


def ascii_digits(x: np.ndarray, width: int) -> np.ndarray:
    """Zero-padded decimal ASCII digits of non-negative integers, shape (N, width)."""
    pow10 = (10 ** np.arange(width - 1, -1, -1, dtype=np.int64)).astype(x.dtype)
    return ((x[:, None] // pow10[None, :]) % 10 + 48).astype(np.uint8)


def format_candump(fr: Frames, interface: str = "can0") -> bytes:
    """``candump -L`` text: ``(1357045200.123456) can0 1DB#AABBCCDDEEFF0011`` one frame a line."""
    n = len(fr)
    buf = np.empty((n, LINE_BYTES), dtype=np.uint8)
    buf[:, 0] = ord("(")
    sec = fr.ts_us // 1_000_000
    # Frames of a second share its digits: format each run of equal seconds once.
    starts = np.flatnonzero(np.concatenate([[True], sec[1:] != sec[:-1]])) if n else np.zeros(0, np.int64)
    runs = np.diff(np.concatenate([starts, [n]]))
    buf[:, 1:11] = np.repeat(ascii_digits(sec[starts], 10), runs, axis=0)
    buf[:, 11] = ord(".")
    buf[:, 12:18] = ascii_digits((fr.ts_us % 1_000_000).astype(np.int32), 6)
    buf[:, 18:25] = np.frombuffer(f") {interface} ".encode(), dtype=np.uint8)
    cid = fr.can_id.astype(np.int64)
    buf[:, 25] = HEX[(cid >> 8) & 0xF]
    buf[:, 26] = HEX[(cid >> 4) & 0xF]
    buf[:, 27] = HEX[cid & 0xF]
    buf[:, 28] = ord("#")
    buf[:, 29:45:2] = HEX[fr.data >> 4]
    buf[:, 30:46:2] = HEX[fr.data & 0xF]
    buf[:, 45] = ord("\n")
    return buf.tobytes()
