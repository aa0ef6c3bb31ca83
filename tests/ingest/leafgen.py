"""Test-side generator of Leaf EV-CAN candump logs and NMEA side files with a known truth.

Frames are encoded with cantools against the project's DBC and sealed with the CRC, so the
reader is checked against an independent encoder, not against itself.
"""

from __future__ import annotations

import gzip
import math
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import reduce
from pathlib import Path

import cantools
import numpy as np

from pipelines.can.crc import crc8
from pipelines.can.decode import LEAF_DBC

DB = cantools.database.load_file(str(LEAF_DBC))


def encode(frame_id: int, values: dict[str, float], counter: int = 0) -> bytes:
    """One frame's payload, CRC sealed where the message has one."""
    msg = DB.get_message_by_frame_id(frame_id)
    vals = {s.name: 0 for s in msg.signals}
    vals.update(values)
    if "RollingCounter" in vals:
        vals["RollingCounter"] = counter % 4
    data = bytearray(msg.encode(vals, scaling=True, strict=False))
    if any(s.name == "CRC" for s in msg.signals):
        data[7] = crc8(bytes(data[:7]))
    return bytes(data)


@dataclass
class Drive:
    """A synthetic drive: 1 Hz truth (speed km/h, V, I discharge+, position) starting at t0 (epoch s)."""

    t0: float
    speed_kmh: np.ndarray
    voltage_v: np.ndarray
    current_a: np.ndarray  # + = discharge
    lat0: float = 50.85
    lon0: float = 4.35

    @property
    def n(self) -> int:
        return len(self.speed_kmh)

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Straight east-bound track: positions at each second."""
        dist_m = np.r_[0.0, np.cumsum((self.speed_kmh[1:] + self.speed_kmh[:-1]) / 2 / 3.6)]
        lon = self.lon0 + np.degrees(dist_m / (6_371_008.8 * math.cos(math.radians(self.lat0))))
        return np.full(self.n, self.lat0), lon

    def energy_kwh(self) -> float:
        """Truth: trapezoid of V·I at 1 Hz (the signals are piecewise constant over each second here)."""
        return float(np.sum(self.voltage_v * self.current_a) / 3.6e6)

    def distance_km(self) -> float:
        return float(np.sum(self.speed_kmh) / 3600)


def make_drive(t0: float, n: int = 600, seed: int = 0) -> Drive:
    rng = np.random.default_rng(seed)
    t = np.arange(n)
    envelope = np.clip(t / 30, 0, 1) * np.clip((n - 1 - t) / 30, 0, 1)
    speed = np.clip((50 + 30 * np.sin(t / 60)) * envelope + rng.normal(0, 0.5, n) * (envelope > 0), 0, None)
    # traction current with regen on braking: negative steps of speed draw current into the pack
    current = 15 + 8 * np.gradient(speed) + speed * 0.6
    current = np.round(current * 2) / 2  # 0.5 A steps: exactly representable
    voltage = np.round((380 - 0.05 * current) * 2) / 2
    return Drive(t0, speed, voltage, current)


def candump_lines(d: Drive, rate_hz: int = 10, iface: str = "can0") -> list[str]:
    """Frames for a drive: 0x1DB/0x284 at ``rate_hz``, SOC/climate 10 Hz subsampled, GIDs 2 Hz."""
    lines: list[tuple[float, str]] = []
    ctr = 0
    soc = 80.0
    for i in range(d.n):
        for k in range(rate_hz):
            ts = d.t0 + i + k / rate_hz + 0.001
            data = encode(0x1DB, {"BatteryCurrent": -d.current_a[i], "BatteryVoltage": d.voltage_v[i]}, ctr)
            ctr += 1
            lines.append((ts, f"1DB#{data.hex().upper()}"))
            lines.append(
                (
                    ts + 0.0003,
                    f"284#{encode(0x284, {'VehicleSpeed': round(d.speed_kmh[i], 2)}).hex().upper()}",
                )
            )
        soc -= d.current_a[i] * d.voltage_v[i] / 3.6e6 / 24 * 100
        lines.append((d.t0 + i + 0.002, f"55B#{encode(0x55B, {'SOC': round(soc, 1)}).hex().upper()}"))
        lines.append(
            (d.t0 + i + 0.003, f"54C#{encode(0x54C, {'AmbientTemp': 12.5, 'ClimateOn': 1}).hex().upper()}")
        )
        lines.append((d.t0 + i + 0.004, f"5BC#{encode(0x5BC, {'GIDs': 200, 'SOH': 90}).hex().upper()}"))
        lines.append(
            (
                d.t0 + i + 0.005,
                f"1DC#{encode(0x1DC, {'DischargePowerLimit': 90, 'ChargePowerLimit': 20}).hex().upper()}",
            )
        )
    lines.sort()
    return [f"({ts:.6f}) {iface} {body}" for ts, body in lines]


def nmea_sentence(body: str) -> str:
    return f"${body}*{reduce(lambda a, c: a ^ ord(c), body, 0):02X}"


def _ddmm(value: float, lat: bool) -> tuple[str, str]:
    hemi = ("N" if value >= 0 else "S") if lat else ("E" if value >= 0 else "W")
    v = abs(value)
    deg = int(v)
    minutes = (v - deg) * 60
    return (f"{deg:02d}{minutes:07.4f}" if lat else f"{deg:03d}{minutes:07.4f}"), hemi


def nmea_lines(d: Drive, alt: np.ndarray | None = None) -> list[str]:
    lat, lon = d.positions()
    alt = np.full(d.n, 60.0) if alt is None else alt
    out = []
    for i in range(d.n):
        dt = datetime.fromtimestamp(d.t0 + i, UTC)
        hms = dt.strftime("%H%M%S.00")
        la, ns = _ddmm(lat[i], True)
        lo, ew = _ddmm(lon[i], False)
        out.append(
            nmea_sentence(
                f"GPRMC,{hms},A,{la},{ns},{lo},{ew},{d.speed_kmh[i] / 1.852:.2f},90.0,{dt:%d%m%y},,,A"
            )
        )
        out.append(nmea_sentence(f"GPGGA,{hms},{la},{ns},{lo},{ew},1,08,0.9,{alt[i]:.1f},M,46.0,M,,"))
    return out


def write_text(path: Path, lines: list[str], gz: bool = False) -> Path:
    text = ("\n".join(lines) + "\n").encode()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(gzip.compress(text) if gz else text)
    return path


def frames_of(lines: list[str]) -> list[tuple[float, int, bytes]]:
    """(timestamp s, CAN id, payload) of candump -L lines: the one source every format writer is fed
    from, so each format is compared with the very frames of its candump twin."""
    out = []
    for line in lines:
        ts, _, frame = line.split(" ")
        cid, data = frame.split("#")
        out.append((float(ts[1:-1]), int(cid, 16), bytes.fromhex(data)))
    return out
