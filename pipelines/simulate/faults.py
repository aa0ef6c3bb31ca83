"""Faults at configurable rates, graded by how much they corrupt a trip.

Trip faults (decided while a trip is simulated): logger time lapses (tunnels, logger drops: all
frames and sentences of a few seconds are missing; the paper saw them in 70-85 % of trips), loss of
GPS fix (void sentences), frozen and jumping positions, GPS speed spikes, altitude steps.
File faults (decided when a day's files are written, see ``writer.py``): corrupt lines, frames with a
bad CRC, duplicated and out-of-order frames, frozen 0x1DB frames with a stuck counter, NMEA
sentences with a bad checksum, a truncated last line, an empty file.

Severity of a fault is the relative error it causes in the trip's battery energy or distance for a
pipeline that integrates what is there with the real time steps (trapezoid): lapses bridge the gap
with a straight line, so a lapse at a non-average current is an energy error (paper Fig. 2). Faults
a pipeline can drop without losing information (bad CRC, duplicates, GPS faults when CAN speed is
used) have severity 0. A trip's severity combines all its lapses; a trip is ``should_reject`` when
it reaches ``REJECT_SEVERITY``. A known set of trips gets one long lapse placed to reach a drawn
target severity, some clearly bad and some just above or below the threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

REJECT_SEVERITY = 0.20  # relative energy or distance error that makes a trip unusable for a fit
ENERGY_FLOOR_KWH = 0.3  # relative errors of tiny trips are measured against at least this
DISTANCE_FLOOR_KM = 1.0


@dataclass(frozen=True)
class FaultConfig:
    """Fault rates. Per-trip rates are probabilities per trip; per-file rates per day file."""

    lapse_trip_prob: float = 0.78  # share of trips with at least one time lapse > 3 s
    lapse_extra_mean: float = 0.8  # Poisson mean of further lapses in such a trip
    lapse_median_s: float = 6.0  # median lapse length (lognormal, 3.5 s minimum)
    gps_loss_prob: float = 0.12
    frozen_position_prob: float = 0.04
    position_jump_prob: float = 0.06
    speed_spike_prob: float = 0.06
    altitude_step_prob: float = 0.06
    severe_trip_prob: float = 0.02  # trips corrupted clearly beyond the threshold
    near_threshold_prob: float = 0.02  # trips placed just above or just below it
    bad_crc_file_prob: float = 0.25
    corrupt_line_file_prob: float = 0.15
    duplicate_file_prob: float = 0.2
    out_of_order_file_prob: float = 0.15
    stuck_counter_file_prob: float = 0.05
    nmea_bad_checksum_file_prob: float = 0.15
    truncated_last_line_prob: float = 0.04
    empty_file_prob: float = 0.03  # of the days the car is not driven: the logger writes nothing

    @classmethod
    def none(cls) -> FaultConfig:
        """No faults at all (clean data, for tests of the physics and the encoders)."""
        return cls(**{k: 0.0 for k in cls.__dataclass_fields__ if k != "lapse_median_s"})


def trapz_kept(y: np.ndarray, keep: np.ndarray) -> float:
    """Trapezoid of 1 Hz samples using only the kept ones, over their real time steps."""
    idx = np.flatnonzero(keep)
    if idx.size < 2:
        return 0.0
    return float(np.sum((y[idx[1:]] + y[idx[:-1]]) * 0.5 * np.diff(idx)))


def trip_severity(power_w: np.ndarray, v_mps: np.ndarray, keep: np.ndarray) -> tuple[float, float, float]:
    """(severity, energy error kWh, distance error km) of a trip window with lost samples."""
    full = np.ones_like(keep)
    e_true = trapz_kept(power_w, full) / 3.6e6
    e_obs = trapz_kept(power_w, keep) / 3.6e6
    d_true = trapz_kept(v_mps, full) / 1000.0
    d_obs = trapz_kept(v_mps, keep) / 1000.0
    sev = max(
        abs(e_obs - e_true) / max(abs(e_true), ENERGY_FLOOR_KWH),
        abs(d_obs - d_true) / max(d_true, DISTANCE_FLOOR_KM),
    )
    return sev, e_obs - e_true, d_obs - d_true


def _gap_errors(y: np.ndarray, length: int) -> np.ndarray:
    """Integration error of removing samples [i, i+length) for every admissible i (1-based neighbours)."""
    cum = np.concatenate([[0.0], np.cumsum((y[1:] + y[:-1]) * 0.5)])  # cum[k] = trapz y[0..k]
    i = np.arange(1, y.size - length)
    a, b = i - 1, i + length
    return (y[a] + y[b]) * 0.5 * (b - a) - (cum[b] - cum[a])


def place_targeted_lapse(
    rng: np.random.Generator, power_w: np.ndarray, v_mps: np.ndarray, target: float
) -> tuple[int, int, float] | None:
    """A lapse (start, length) in a trip window whose severity is as close to ``target`` as possible."""
    e_true = abs(float(np.sum((power_w[1:] + power_w[:-1]) * 0.5))) / 3.6e6
    d_true = float(np.sum((v_mps[1:] + v_mps[:-1]) * 0.5)) / 1000.0
    best: tuple[int, int, float] | None = None
    for length in rng.permutation(np.arange(20, 301, 10)):
        if length > power_w.size - 20:
            continue
        ee = np.abs(_gap_errors(power_w, int(length))) / 3.6e6 / max(e_true, ENERGY_FLOOR_KWH)
        de = np.abs(_gap_errors(v_mps, int(length))) / 1000.0 / max(d_true, DISTANCE_FLOOR_KM)
        sev = np.maximum(ee, de)
        k = int(np.argmin(np.abs(sev - target)))
        if best is None or abs(sev[k] - target) < abs(best[2] - target):
            best = (k + 1, int(length), float(sev[k]))
    return best


def lapse_lengths(rng: np.random.Generator, cfg: FaultConfig) -> list[int]:
    """Lengths (s) of the ordinary lapses of one trip: none, or one plus a Poisson number more."""
    if rng.random() >= cfg.lapse_trip_prob:
        return []
    n = 1 + rng.poisson(cfg.lapse_extra_mean)
    raw = 3.5 + rng.lognormal(np.log(max(cfg.lapse_median_s - 3.5, 0.5)), 0.8, n)
    return [int(np.ceil(x)) for x in np.minimum(raw, 120.0)]


def target_severity(rng: np.random.Generator, cfg: FaultConfig) -> float | None:
    """Drawn target severity for a trip chosen for heavy corruption (None for most trips)."""
    u = rng.random()
    if u < cfg.severe_trip_prob:
        return float(rng.uniform(0.35, 1.2))
    if u < cfg.severe_trip_prob + cfg.near_threshold_prob:
        side = rng.choice([-1.0, 1.0])
        return float(REJECT_SEVERITY * (1.0 + side * rng.uniform(0.06, 0.3)))
    return None
