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


# ------------------------------------------------------------------------------------ Leaf Spy
def _degmin(x: float) -> str:
    deg = int(abs(x))
    s = f"{deg} {(abs(x) - deg) * 60:.5f}"
    return "-" + s if x < 0 else s


def leafspy_corpus(vehicle_dir: Path, days: int = 30, seed: int = 0, tz: str = "Europe/Brussels") -> dict:
    """A realistic owner's Leaf Spy Pro corpus (a 2013 Leaf, 24 kWh, SOH 85 %), one file per day, with the
    traits real logs have: rows every 5 s with 5-20 s gaps, a reversing start (signed −3.6 km/h), a 95 °C
    ambient sentinel row on some days, a field-count change mid-file (155-field header, 158-field rows
    after an app update), and both date orders (European files, some without the epoch column's value).

    Writes ``vehicle.toml`` (format and zone only: the car is recognised from its ``AHr``) and returns
    the truth: ``data_lines`` (rows written) and ``distance_km`` (trapezoids of |speed| over each
    drive's real steps), ``days`` (local dates).
    """
    from zoneinfo import ZoneInfo

    from pipelines.ingest.formats.leafspy import EXTRA, HEADER_155

    zone = ZoneInfo(tz)
    rng = np.random.default_rng(seed)
    vehicle_dir.mkdir(parents=True, exist_ok=True)
    (vehicle_dir / "vehicle.toml").write_text(f'format = "leafspy"\ntimezone = "{tz}"\n')
    names = HEADER_155 + EXTRA[:3]
    data_lines = 0
    distance_km = 0.0
    dates = []
    day0 = datetime(2013, 4, 1, tzinfo=zone)
    for k in range(days):
        day = day0.date().fromordinal(day0.date().toordinal() + k)
        dates.append(day)
        european = k % 2 == 1
        no_epoch = european and day.day > 12 and k % 4 == 3  # the date itself must then tell its order
        widen_at = rng.integers(20, 200) if k % 3 == 0 else None  # rows grow to 158 fields part-way
        sentinel = k % 5 == 2
        lines = [",".join(HEADER_155)]
        row_no = 0
        parked_until = 0.0
        for start_h in sorted(rng.choice([7, 8, 12, 17, 18], size=int(rng.integers(1, 4)), replace=False)):
            t = datetime(
                day.year, day.month, day.day, int(start_h), int(rng.integers(0, 50)), tzinfo=zone
            ).timestamp()
            t = max(t, parked_until)  # drives never overlap: parked at least 20 min between them
            n = int(rng.integers(150, 400))
            prev: tuple[float, float] | None = None
            for i in range(n):
                envelope = min(1.0, i / 12, (n - 1 - i) / 12)
                speed = max(0.0, (45 + 30 * math.sin(i / 25)) * envelope + rng.normal(0, 0.5))
                if 1 <= i <= 4:
                    speed = -3.6  # backing out of the drive
                amps = 12 + 0.6 * abs(speed) + rng.normal(0, 1)
                ambient_f = 203.0 if sentinel and i == n // 2 else 59.0 + rng.normal(0, 1)
                local = datetime.fromtimestamp(t, zone)
                v = {c: "0" for c in names}
                v.update(
                    {
                        "Date/Time": local.strftime("%d/%m/%Y %H:%M:%S" if european else "%m/%d/%Y %H:%M:%S"),
                        "Lat": _degmin(50.85 + row_no * 1e-4),  # drives continue from where they parked
                        "Long": _degmin(4.35),
                        "Elv": "55",
                        "Speed": f"{speed:.2f}",
                        "Gids": "180",
                        "SOC": "652086",
                        "AHr": "561000",  # 56.1 Ah at SOH 85 %: a 66 Ah (24 kWh) pack when new
                        "SOH": "85.00",
                        "Pack Volts": "371.5",
                        "Pack Amps": f"{amps:.2f}",
                        "VIN": "SJNFAAZE0U6012345",
                        "Ambient": f"{ambient_f:.1f}",
                        "epoch time": "" if no_epoch else f"{t:.0f}",
                        "Est Pwr Htr(250w)": "0",
                        "Plug State": "0",
                        "Pack T4 F": "none",
                    }
                )
                width = 158 if widen_at is not None and row_no >= widen_at else 155
                lines.append(",".join(v[c] for c in names[:width]))
                row_no += 1
                if prev is not None:
                    distance_km += (abs(prev[1]) + abs(speed)) / 2 * (t - prev[0]) / 3600
                prev = (t, speed)
                t += 5 if rng.random() > 0.05 else float(rng.integers(6, 21))  # 5-20 s gaps
            parked_until = t + 1200
        data_lines += row_no
        name = f"Log_U6012345_{day:%y%m%d}_{k:04X}.csv"
        (vehicle_dir / name).write_text("\n".join(lines) + "\n")
    return {"data_lines": data_lines, "distance_km": distance_km, "days": dates}


def corrupt_crc(log: Path) -> None:
    """Flip the CRC byte of every other 0x1DB frame of a gzip candump log: over the share the telemetry
    suite allows (5 %), so the day is quarantined for ``crc_pass_rate``."""
    with gzip.open(log, "rt") as fh:
        lines = fh.read().splitlines()
    out, seen = [], 0
    for line in lines:
        if " 1DB#" in line and (seen := seen + 1) % 2 == 0:
            line = f"{line[:-2]}{int(line[-2:], 16) ^ 0xFF:02X}"
        out.append(line)
    with gzip.open(log, "wt") as fh:
        fh.write("\n".join(out) + "\n")
