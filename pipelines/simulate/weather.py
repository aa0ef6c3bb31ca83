"""Brussels (Uccle) weather by day and hour for the simulated dates.

Monthly climate normals from leaf-physics.md, a day-to-day anomaly that persists (AR(1)), a daily
cycle with its minimum before dawn and maximum mid-afternoon, and the two known oddities of the
paper's years: a very cold March 2013 and a record-warm 2014. The result is a smooth function of
time (hourly knots, linear in between) so a trip sees the temperature change as it drives.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime, time, timedelta
from zoneinfo import ZoneInfo

import numpy as np

# Uccle monthly mean temperature, °C (leaf-physics.md).
MONTHLY_MEAN_C = np.array([3.6, 4.1, 7.0, 10.1, 13.8, 16.8, 18.9, 18.5, 15.3, 11.5, 7.2, 4.3])
# Daily swing (max - min), °C: about 5 in winter and 9 in summer.
MONTHLY_SWING_C = np.array([5.0, 5.5, 7.0, 8.0, 8.5, 9.0, 9.0, 8.5, 8.0, 7.0, 5.5, 5.0])
# Departures of particular years/months from the normals (°C).
YEAR_ANOMALY_C = {2013: -0.4, 2014: 1.3}
MONTH_ANOMALY_C = {(2013, 3): -3.5}
ANOMALY_SD_C = 2.8  # sd of the daily anomaly
ANOMALY_PHI = 0.75  # day-to-day persistence of the anomaly


@dataclass(frozen=True)
class Weather:
    """Hourly ambient temperature knots (UTC epoch seconds, °C)."""

    hour_epoch_s: np.ndarray
    temp_c: np.ndarray

    def ambient_c(self, epoch_s: np.ndarray | float) -> np.ndarray:
        """Ambient temperature at the given UTC epoch seconds, linear between hourly knots."""
        return np.interp(epoch_s, self.hour_epoch_s, self.temp_c)


def _normal(day_of_year: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Monthly table interpolated smoothly over the year (knots at mid-month, periodic)."""
    mid = (np.arange(12) + 0.5) * 365.25 / 12
    xp = np.concatenate([mid - 365.25, mid, mid + 365.25])
    fp = np.concatenate([table, table, table])
    return np.interp(day_of_year, xp, fp)


def make_weather(start: date, end: date, seed: int, tz: ZoneInfo) -> Weather:
    """Weather from the day before ``start`` to two days after ``end`` (trips cross midnight)."""
    rng = np.random.default_rng([seed, 0x57EA7])
    first = start - timedelta(days=1)
    days = [first + timedelta(days=i) for i in range((end - first).days + 3)]
    n = len(days)
    # Persistent daily anomaly: AR(1) with stationary sd ANOMALY_SD_C.
    noise = rng.normal(0.0, ANOMALY_SD_C * np.sqrt(1 - ANOMALY_PHI**2), n)
    anomaly = np.empty(n)
    anomaly[0] = rng.normal(0.0, ANOMALY_SD_C)
    for i in range(1, n):  # n is days (hundreds), not samples: a loop is fine here
        anomaly[i] = ANOMALY_PHI * anomaly[i - 1] + noise[i]
    doy = np.array([d.timetuple().tm_yday - 0.5 for d in days], dtype=float)
    shift = np.array(
        [YEAR_ANOMALY_C.get(d.year, 0.0) + MONTH_ANOMALY_C.get((d.year, d.month), 0.0) for d in days]
    )
    daily_mean = _normal(doy, MONTHLY_MEAN_C) + anomaly + shift
    swing = _normal(doy, MONTHLY_SWING_C) * rng.uniform(0.6, 1.4, n)  # cloudy days swing less
    # Hourly knots in local time: min near 05:00, max near 15:00.
    midnight = np.array([datetime.combine(d, time(0), tz).timestamp() for d in days])
    hours = np.arange(24)
    epoch = (midnight[:, None] + hours[None, :] * 3600.0).ravel()
    # Local clock hour of every knot (DST days are 23/25 h long; the knots stay on UTC hours).
    day_pos = np.repeat(np.arange(n), 24) + np.tile(hours, n) / 24.0
    mean_h = np.interp(day_pos, np.arange(n) + 0.5, daily_mean)  # no steps at midnight
    swing_h = np.interp(day_pos, np.arange(n) + 0.5, swing)
    local_hour = np.tile(hours, n).astype(float)
    cycle = np.cos(2 * np.pi * (local_hour - 15.0) / 24.0) + 0.25 * np.cos(
        4 * np.pi * (local_hour - 15.0) / 24
    )
    temp = mean_h + 0.5 * swing_h * cycle / 1.0
    order = np.argsort(epoch, kind="stable")
    return Weather(hour_epoch_s=epoch[order], temp_c=temp[order])
