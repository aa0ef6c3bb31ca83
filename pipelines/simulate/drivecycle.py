"""Speed against time for one drive along a route.

The drive is built on the route's distance grid: a target speed at every point (limit, traffic,
driver, slow wander), zero at red lights, stop signs, congestion waves and stops with the car on,
and lower through turns and roundabouts. Acceleration and braking limits are imposed exactly in
closed form: with constant limits a and d, the fastest admissible profile is

    v²(s) = min( vT²(s), min_{j<=s} vT²(j) + 2a(s - j), min_{j>=s} vT²(j) + 2d(j - s) )

and both inner minima are running minima (``np.minimum.accumulate``), so no per-point loop is
needed. Time follows from ds / v; dwells at stops are added, and the result is resampled at 1 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from pipelines.simulate.drivers import Driver
from pipelines.simulate.routes import DS_M, KIND_CODE, Route

TRAFFIC_FACTOR = np.array([0.86, 0.94, 0.96, 0.96])  # by kind: urban, rural, ring, motorway
RUSH_HOURS = ((7.0, 9.5), (16.0, 19.0))


@dataclass(frozen=True)
class DriveCycle:
    """A drive sampled at 1 Hz from departure (v = 0) to arrival (v = 0)."""

    v_mps: np.ndarray
    s_m: np.ndarray  # distance along the route at each second
    congested: bool
    n_car_on_stops: int


def is_rush(local_hour: float, weekday: bool) -> bool:
    """Whether a departure falls in the Brussels rush hours."""
    return weekday and any(a <= local_hour <= b for a, b in RUSH_HOURS)


def _slow_noise(rng: np.random.Generator, n: int, scale_pts: int, sd: float) -> np.ndarray:
    """Smooth zero-mean wander: normal knots every ``scale_pts`` points, linear in between."""
    knots = rng.normal(0.0, sd, n // scale_pts + 2)
    return np.interp(np.arange(n) / scale_pts, np.arange(knots.size), knots)


def target_speed(
    route: Route,
    driver: Driver,
    rng: np.random.Generator,
    rush: bool,
    car_on_stops_s: list[float],
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Target speed (m/s) at every route point and dwell time (s) where the car stops."""
    n = route.s_m.size
    vt = route.limit_mps * TRAFFIC_FACTOR[route.kind] * driver.speed_factor
    vt = vt * (1.0 + _slow_noise(rng, n, 150, 0.05))
    dwell = np.zeros(n)
    # Turns, roundabouts and ramps.
    vt[route.dips_idx] = np.minimum(
        vt[route.dips_idx], route.dips_mps * rng.uniform(0.85, 1.15, route.dips_idx.size)
    )
    # Traffic lights: red about 45 % of the time.
    red = route.lights[rng.random(route.lights.size) < 0.45]
    dwell[red] = rng.uniform(3.0, 50.0, red.size)
    # Stop and yield signs: a full stop about half the time, else a slow roll.
    signs = route.stop_signs
    full = rng.random(signs.size) < 0.5
    dwell[signs[full]] = rng.uniform(0.5, 4.0, full.sum())
    vt[signs[~full]] = np.minimum(vt[signs[~full]], 4.0)
    # Congestion on the ring road and motorways at rush hour.
    fast = np.flatnonzero(route.kind >= KIND_CODE["ring"])
    congested = False
    if rush and fast.size > 500 and rng.random() < 0.7:
        congested = True
        for _ in range(rng.integers(1, 3)):
            length = int(rng.uniform(1500, 6000) / DS_M)
            a = fast[rng.integers(0, fast.size)]
            b = min(a + length, n - 1)
            seg = slice(a, b)
            vt[seg] = np.minimum(vt[seg], rng.uniform(4.0, 14.0))
            waves = np.arange(a, b, int(rng.uniform(150, 450) / DS_M))
            go = waves[rng.random(waves.size) < 0.5]
            dwell[go] = rng.uniform(1.0, 20.0, go.size)
    # Stops with the car on (drop-offs, a parcel, a bakery): somewhere mid-route.
    for d in car_on_stops_s:
        i = int(rng.uniform(0.25, 0.85) * (n - 1))
        dwell[i] = d
    stop = dwell > 0
    stop[0] = stop[-1] = True
    vt[stop] = 0.0
    return vt, dwell, congested


def profile(vt: np.ndarray, accel: float, decel: float) -> np.ndarray:
    """Fastest speed profile under target ``vt`` with acceleration/braking limits.

    Drivers (and the 80 kW motor) accelerate less hard towards motorway speeds, so the
    acceleration limit at a point falls with the target speed there; any limit that varies by
    position keeps the closed form: with A(s) = ∫ 2a ds, v²(s) <= A(s) + min_{j<=s} (vT²(j) - A(j)).
    """
    v2 = vt**2
    a_pt = accel * np.minimum(1.0, 11.0 / np.maximum(vt, 1.0)) ** 0.8
    big_a = np.concatenate([[0.0], np.cumsum(2 * a_pt[1:] * DS_M)])
    fwd = big_a + np.minimum.accumulate(v2 - big_a)
    big_d = np.concatenate([[0.0], np.cumsum(2 * decel * np.full(vt.size - 1, DS_M))])
    bwd = -big_d + np.minimum.accumulate((v2 + big_d)[::-1])[::-1]
    return np.sqrt(np.maximum(np.minimum(v2, np.minimum(fwd, bwd)), 0.0))


def to_time(v: np.ndarray, dwell: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """1 Hz samples (v, s) of a distance-grid profile, dwelling at the stops."""
    dt = 2 * DS_M / np.maximum(v[1:] + v[:-1], 0.2)
    arrive = np.concatenate([[0.0], np.cumsum(dt)]) + np.concatenate([[0.0], np.cumsum(dwell)[:-1]])
    stops = np.flatnonzero(dwell > 0)
    t_knots = np.concatenate([arrive, arrive[stops] + dwell[stops]])
    s_knots = np.concatenate([np.arange(v.size) * DS_M, stops * DS_M])
    v_knots = np.concatenate([v, np.zeros(stops.size)])
    order = np.lexsort((np.concatenate([np.zeros(v.size), np.ones(stops.size)]), t_knots))
    t_knots, s_knots, v_knots = t_knots[order], s_knots[order], v_knots[order]
    # Departure at t = 0 after the initial dwell is zero; arrival sample is the last second.
    t_end = float(t_knots[-1])
    t = np.arange(0.0, np.ceil(t_end) + 1.0)
    v_t = np.interp(t, t_knots, v_knots)
    s_t = np.interp(t, t_knots, s_knots)
    v_t[-1] = 0.0
    # Driver smoothing: real speed traces have rounded corners (jerk is limited).
    k = np.array([0.25, 0.5, 0.25])
    v_s = np.convolve(np.pad(v_t, 1, mode="edge"), k, mode="valid")
    v_s[v_t == 0.0] = 0.0
    return v_s, s_t


def _traffic_jitter(rng: np.random.Generator, v: np.ndarray) -> np.ndarray:
    """Second-to-second speed wander of real traffic (AR(1), a few % of speed); stops stay stops.

    Without it the closed-form profile cruises at exactly constant speed, and the 1 Hz acceleration
    distribution is far more peaked at zero than real data (see realism.py).
    """
    phi = 0.85
    w = rng.normal(0.0, 0.035 * np.sqrt(1 - phi**2), v.size + 50)
    n = lfilter([1.0], [1.0, -phi], w)[50:]
    out = v * (1.0 + n)
    out[v == 0.0] = 0.0
    return np.maximum(out, 0.0)


def drive(
    route: Route,
    driver: Driver,
    rng: np.random.Generator,
    local_hour: float,
    weekday: bool,
    car_on_stops_s: list[float],
) -> DriveCycle:
    """One drive of ``route`` by ``driver`` departing at ``local_hour``."""
    vt, dwell, congested = target_speed(route, driver, rng, is_rush(local_hour, weekday), car_on_stops_s)
    a = driver.accel_mps2 * rng.uniform(0.85, 1.1)
    d = driver.decel_mps2 * rng.uniform(0.85, 1.1)
    v = profile(vt, a, d)
    v_t, s_t = to_time(v, dwell)
    v_t = _traffic_jitter(rng, v_t)
    return DriveCycle(v_mps=v_t, s_m=s_t, congested=congested, n_car_on_stops=len(car_on_stops_s))
