"""Derived columns and per-second quality flags on the 1 Hz table (paper section 3).

Input: the resampled frame with ``ts_us``, battery V/I/P, ``speed_can_kmh`` (may be all null),
``lat``/``lon``/``alt_m``/``gps_fix`` (may be all null) and ``source_trip``. Everything here is
vectorised numpy over the whole day.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipelines.ingest.quality import ACCEL_LIMIT_MPS2, FLAG, apply_bounds, flag_derived
from pipelines.vehicles.profiles import VehicleProfile

EARTH_RADIUS_M = 6_371_008.8
LAPSE_FACTOR = 3.0  # a lapse is a step longer than 3 nominal cadences (> 3 s at 1 Hz, the paper's rule)
MAX_INTEGRATE_GAP_S = 60.0  # beyond this (or 12 cadences) a gap is the car off: nothing integrated across
# Altitude is smoothed over ±300 m of distance. GPS vertical error is correlated for tens of seconds,
# so a ±100 m window passes it through: on the simulated two years it inflated the summed climb to
# 1.72× the truth (and shrank B_climb by as much); ±300 m gives 1.04× with the best correlation per
# trip (0.87), ±500 m starts to flatten real grades (0.80×).
ALT_HALF_WINDOW_KM = 0.3
SPIKE_KMH = 200.0


def haversine_m(lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray) -> np.ndarray:
    """Great-circle distance in metres between arrays of points in degrees."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp = p2 - p1
    dl = np.radians(lon2 - lon1)
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0, 1)))


def accel_monotonic(t_s: np.ndarray, v_kmh: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Acceleration (m/s²) at each point, averaged over up to three points where speed is monotonic.

    Uses the centred difference over (i-1, i+1) when the three speeds rise or fall monotonically,
    else the two-point backward difference (i-1, i). ``ok[i]`` says the step i-1 → i is usable
    (no lapse, same trip); where neither difference is usable the value is null (NaN).
    """
    n = len(v_kmh)
    a = np.full(n, np.nan)
    if n < 2:
        return a
    v = v_kmh / 3.6
    back = np.full(n, np.nan)
    dt = np.diff(t_s)
    with np.errstate(invalid="ignore", divide="ignore"):
        back[1:] = np.where(ok[1:], np.diff(v) / dt, np.nan)
    fwd = np.r_[back[1:], np.nan]
    ok_fwd = np.r_[ok[1:], False]
    d1 = np.r_[np.nan, np.diff(v)]
    d2 = np.r_[np.diff(v), np.nan]
    mono = ok & ok_fwd & (((d1 >= 0) & (d2 >= 0)) | ((d1 <= 0) & (d2 <= 0)))
    centred = np.full(n, np.nan)
    if n >= 3:
        with np.errstate(invalid="ignore", divide="ignore"):
            centred[1:-1] = (v[2:] - v[:-2]) / (t_s[2:] - t_s[:-2])
    a = np.where(mono, centred, back)
    a = np.where(np.isnan(a) & ok_fwd, fwd, a)  # first point of a run: forward difference
    return a


def smooth_along_distance(
    cum_km: np.ndarray, alt: np.ndarray, half_km: float = ALT_HALF_WINDOW_KM
) -> np.ndarray:
    """Mean altitude of the valid points within ±``half_km`` of distance (NaN where none)."""
    valid = ~np.isnan(alt)
    csum = np.r_[0.0, np.cumsum(np.where(valid, alt, 0.0))]
    ccnt = np.r_[0, np.cumsum(valid)]
    lo = np.searchsorted(cum_km, cum_km - half_km, side="left")
    hi = np.searchsorted(cum_km, cum_km + half_km, side="right")
    cnt = ccnt[hi] - ccnt[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, (csum[hi] - csum[lo]) / cnt, np.nan)


def derive(
    df: pl.DataFrame, cadence_s: float, has_can_speed: bool, profile: VehicleProfile | None = None
) -> pl.DataFrame:
    """Add speed, distance, acceleration, altitude smoothing, energy and quality columns.

    With ``profile``, values outside its bounds are nulled first and flagged (``quality_flags``,
    ``pipelines.ingest.quality``); speeds are signed (reversing), distance counts |v|.
    """
    n = df.height
    if profile is not None:
        df, flags = apply_bounds(df, profile)
    else:
        flags = np.zeros(n, np.int32)
    t = df["ts_us"].to_numpy().astype(np.float64) / 1e6
    trip = df["source_trip"].fill_null(-1).to_numpy()
    lapse = np.r_[np.nan, np.diff(t)] if n else np.zeros(0)
    same_trip = np.r_[False, trip[1:] == trip[:-1]] if n else np.zeros(0, bool)
    lapse_limit = LAPSE_FACTOR * max(cadence_s, 1.0)
    is_lapse = np.nan_to_num(lapse, nan=0.0) > lapse_limit
    integrable = same_trip & (np.nan_to_num(lapse, nan=np.inf) <= max(MAX_INTEGRATE_GAP_S, 12 * cadence_s))

    lat = df["lat"].cast(pl.Float64).to_numpy()
    lon = df["lon"].cast(pl.Float64).to_numpy()
    fix = df["gps_fix"].fill_null(False).to_numpy() & ~np.isnan(lat) & ~np.isnan(lon)
    d_m = np.full(n, np.nan)
    if n > 1:
        d_m[1:] = haversine_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    pair_fix = np.r_[False, fix[1:] & fix[:-1]] if n else np.zeros(0, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        speed_gps = np.where(pair_fix & same_trip, d_m / lapse * 3.6, np.nan)

    speed_can = df["speed_can_kmh"].cast(pl.Float64).to_numpy()
    use_can = ~np.isnan(speed_can) if has_can_speed else np.zeros(n, bool)
    speed = np.where(use_can, speed_can, speed_gps)
    # "" (no speed) as a string, not None: an all-None array is of object dtype, which polars cannot cast
    source = np.where(use_can, "can", np.where(np.isnan(speed_gps), "", "gps"))

    v = np.nan_to_num(speed, nan=0.0)
    v_abs = np.abs(v)  # reversing (a signed, negative speed) covers distance too
    step_km = np.zeros(n)
    step_km[1:] = (v_abs[1:] + v_abs[:-1]) / 2 * lapse[1:] / 3600
    step_km = np.where(integrable, step_km, 0.0)
    cum_km = np.cumsum(step_km)

    p = df["battery_power_kw"].cast(pl.Float64).to_numpy()
    pz = np.nan_to_num(p, nan=0.0)
    nulled = (flags & (FLAG["voltage"] | FLAG["current"] | FLAG["power"])) != 0
    known = ~np.isnan(p)
    if nulled.any() and known.any():
        # a value nulled as impossible is a second of driving all the same: its energy is the trapezoid of
        # its neighbours (a missing sample stays 0, as before)
        pz = np.where(nulled, np.interp(t, t[known], p[known]), pz)
    step_kwh = np.zeros(n)
    step_kwh[1:] = (pz[1:] + pz[:-1]) / 2 * lapse[1:] / 3600
    step_kwh = np.where(integrable, step_kwh, 0.0)

    accel = accel_monotonic(t, v, integrable & ~is_lapse)
    alt = df["alt_m"].cast(pl.Float64).to_numpy()
    alt_smooth = smooth_along_distance(cum_km, alt)

    # Quality: a GPS step longer than the speed allows, or a GPS-implied speed far above the CAN's.
    vmax = np.fmax(np.r_[np.nan, v_abs[:-1]] if n else v_abs, v_abs)
    allowed_m = np.where(use_can, vmax, SPIKE_KMH) / 3.6 * np.nan_to_num(lapse, nan=0.0) * 1.5 + 50.0
    position_jump = pair_fix & same_trip & (np.nan_to_num(d_m, nan=0.0) > allowed_m)
    sg = np.nan_to_num(speed_gps, nan=0.0)
    speed_spike = (sg > SPIKE_KMH) | (use_can & (sg > 1.5 * np.nan_to_num(speed_can, nan=0.0) + 20.0))

    current = df["battery_current_a"].cast(pl.Float64).to_numpy()
    # Charging: current into the pack with the car standing for a while (regen stops below ~7 km/h).
    still = pl.Series(v_abs).rolling_max(11, min_samples=1, center=True).to_numpy() < 0.5
    charging = (np.nan_to_num(current, nan=0.0) < -1.0) & still
    if "plugged" in df.columns:
        # a plugged car standing is charging whatever its neighbours (rows may be minutes apart)
        charging |= df["plugged"].fill_null(False).to_numpy() & (v_abs < 0.5)
    flags = flag_derived(flags, accel, position_jump, speed_spike)
    with np.errstate(invalid="ignore"):
        accel = np.where(np.abs(accel) > ACCEL_LIMIT_MPS2, np.nan, accel)

    return df.with_columns(
        pl.Series("speed_gps_kmh", speed_gps),
        pl.Series("speed_kmh", speed),
        pl.Series("speed_source", source, dtype=pl.String).replace("", None),
        pl.Series("alt_smooth_m", alt_smooth),
        pl.Series("step_distance_km", step_km),
        pl.Series("accel_mps2", accel),
        pl.Series("step_energy_kwh", step_kwh),
        pl.Series("lapse_s", lapse),
        pl.Series("is_lapse", is_lapse),
        pl.Series("gps_fix", fix),
        pl.Series("position_jump", position_jump),
        pl.Series("speed_spike", speed_spike),
        pl.Series("charging", charging),
        pl.Series("quality_flags", flags, dtype=pl.Int32),
    ).with_columns(
        pl.col(c).fill_nan(None)
        for c in ("speed_gps_kmh", "speed_kmh", "alt_smooth_m", "accel_mps2", "lapse_s")
    )
