"""The simulator's per-second state: a bundle of equal-length numpy columns.

Every logged second of a vehicle is one row: what the car really did (true speed, power, ...) and
what its GPS receiver reported. Frames and NMEA sentences are encoded from these rows; the truth is
integrated from them. ``drop`` marks seconds lost to a logger lapse (no frame, no sentence).
"""

from __future__ import annotations

import numpy as np

FIELDS: dict[str, type] = {
    "sec": np.int64,  # UTC epoch second; the state is the mean over [sec, sec + 1)
    "mode": np.int8,  # 0 car on at standstill, 1 driving part of a session, 2 charging
    "speed_kmh": np.float64,
    "power_w": np.float64,  # battery terminal power V·I, + = discharge
    "voltage_v": np.float64,
    "current_a": np.float64,  # + = discharge
    "soc_pct": np.float64,
    "gids": np.float64,
    "soh_pct": np.float64,
    "charge_lim_kw": np.float64,
    "discharge_lim_kw": np.float64,
    "ambient_c": np.float64,
    "hvac_on": np.bool_,
    "ac_on": np.bool_,
    "defrost_on": np.bool_,
    "heater_w": np.float64,
    "startup": np.bool_,  # first second after wake-up: start-up sentinels on 0x1DC and 0x5BC
    "drop": np.bool_,  # lost to a logger lapse
    "gps_fix": np.bool_,
    "gps_lat": np.float64,
    "gps_lon": np.float64,
    "gps_alt": np.float64,
    "gps_sog_kn": np.float64,
    "gps_course": np.float64,
    "gps_sats": np.int8,
    "gps_hdop": np.float64,
}

Samples = dict[str, np.ndarray]


def empty(n: int = 0) -> Samples:
    """Columns of length ``n``, zero-filled."""
    return {k: np.zeros(n, dtype=t) for k, t in FIELDS.items()}


def concat(chunks: list[Samples]) -> Samples:
    """Rows of several chunks, in the given order."""
    if not chunks:
        return empty(0)
    return {k: np.concatenate([c[k] for c in chunks]) for k in FIELDS}


def take(s: Samples, mask_or_idx: np.ndarray) -> Samples:
    """The selected rows."""
    return {k: v[mask_or_idx] for k, v in s.items()}
