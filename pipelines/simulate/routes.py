"""Recurring routes around outer Brussels over a realistic elevation field.

A route is a path sampled every ``DS_M`` metres with, at each point, its road kind, speed limit,
position, elevation and grade, plus the places where traffic can stop the car (lights, stop signs)
or slow it (turns, roundabouts, ramps). Routes are built once per vehicle from its seed and driven
many times; each drive draws its own lights and traffic (see ``drivecycle.py``).

The terrain is one shared field for every vehicle (a fixed seed), so two routes through the same
place climb the same hill: about 15 m in the canal/Senne valley to 130 m towards the Sonian Forest
(south-east), rolling countryside with grades mostly under 5 %, locally 8-10 %.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DS_M = 2.0  # path resolution, m
CENTRE = (50.846, 4.352)  # Brussels, degrees
M_PER_DEG_LAT = 111_320.0
M_PER_DEG_LON = M_PER_DEG_LAT * np.cos(np.radians(CENTRE[0]))

KINDS = ("urban", "rural", "ring", "motorway")
# Destinations are drawn at most this net grade from home (rise over route length). Short errands
# across the steepest parts of the city would otherwise regenerate more than the paper ever saw
# (regen share per trip up to about 40 %); docs/simulator.md lists this as a simplification.
MAX_NET_GRADE = 0.004
KIND_CODE = {k: i for i, k in enumerate(KINDS)}
LIMIT_KMH = {"urban": 50.0, "rural": 80.0, "ring": 110.0, "motorway": 120.0}

# Recurring routes: (kind, length km) legs from home outwards; the way back is the reverse.
ROUTE_LEGS: dict[str, tuple[tuple[str, float], ...]] = {
    "commute_a": (("urban", 2.0), ("ring", 8.0), ("motorway", 9.0), ("urban", 2.5)),
    "commute_b": (("urban", 1.5), ("rural", 7.5), ("urban", 4.0)),
    "shop": (("urban", 3.4),),
    "school": (("urban", 3.1),),
    "city": (("urban", 1.5), ("ring", 4.0), ("urban", 6.5)),
    "rural": (("urban", 1.0), ("rural", 14.0)),
    "sport": (("urban", 1.2), ("rural", 5.0), ("urban", 1.5)),
    "long": (("urban", 1.5), ("ring", 8.0), ("motorway", 38.0), ("urban", 3.0)),
}


def _terrain_waves() -> tuple[np.ndarray, ...]:
    """Fixed terrain components: amplitude (m), wavelength (m), direction, phase."""
    rng = np.random.default_rng(2013_2014)
    amp = np.array([16.0, 10.0, 5.5, 3.0, 1.5, 0.8])
    wl = np.array([7000.0, 3600.0, 1900.0, 950.0, 480.0, 260.0])
    ang = rng.uniform(0, np.pi, amp.size)
    phase = rng.uniform(0, 2 * np.pi, amp.size)
    return amp, wl, ang, phase


_WAVES = _terrain_waves()


def elevation_m(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """Terrain height above sea level at WGS84 positions (m), within about 15-130 m."""
    x = (np.asarray(lon) - CENTRE[1]) * M_PER_DEG_LON
    y = (np.asarray(lat) - CENTRE[0]) * M_PER_DEG_LAT
    amp, wl, ang, phase = _WAVES
    proj = x[..., None] * np.cos(ang) + y[..., None] * np.sin(ang)
    waves = (amp * np.sin(2 * np.pi * proj / wl + phase)).sum(axis=-1)
    trend = 0.0028 * (0.6 * x - 0.8 * y)  # rises towards the south-east (Sonian Forest)
    valley = -28.0 * np.exp(-(((x + 1500.0) / 1800.0) ** 2))  # canal and Senne, running N-S
    raw = 68.0 + trend + waves + valley
    return 72.0 + 57.0 * np.tanh((raw - 72.0) / 57.0)  # soft bounds 15..129 m


@dataclass(frozen=True)
class Route:
    """A path with everything drive cycles and GPS need, sampled every DS_M metres."""

    name: str
    s_m: np.ndarray
    kind: np.ndarray  # int8 code into KINDS
    limit_mps: np.ndarray
    lat: np.ndarray
    lon: np.ndarray
    elev_m: np.ndarray
    grade: np.ndarray  # sin(theta), + = uphill in the direction of travel
    heading_deg: np.ndarray  # compass course, 0 = north
    lights: np.ndarray  # indices of traffic lights
    stop_signs: np.ndarray  # indices of stop/yield junctions
    dips_idx: np.ndarray  # indices of turns, roundabouts, ramps
    dips_mps: np.ndarray  # speed through each dip

    @property
    def length_km(self) -> float:
        return float(self.s_m[-1]) / 1000.0

    def reversed(self, name: str) -> Route:
        """The same road driven the other way."""
        n = self.s_m.size
        flip = lambda idx: np.sort(n - 1 - idx)  # noqa: E731 - tiny local helper
        order = np.argsort(n - 1 - self.dips_idx)
        return Route(
            name=name,
            s_m=self.s_m[-1] - self.s_m[::-1],
            kind=self.kind[::-1].copy(),
            limit_mps=self.limit_mps[::-1].copy(),
            lat=self.lat[::-1].copy(),
            lon=self.lon[::-1].copy(),
            elev_m=self.elev_m[::-1].copy(),
            grade=-self.grade[::-1],
            heading_deg=(self.heading_deg[::-1] + 180.0) % 360.0,
            lights=flip(self.lights),
            stop_signs=flip(self.stop_signs),
            dips_idx=(n - 1 - self.dips_idx)[order],
            dips_mps=self.dips_mps[order],
        )


def _leg_heading(rng: np.random.Generator, kind: str, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Heading increments (rad per point) and the indices of sharp turns for one leg."""
    curv_sd = {"urban": 0.004, "rural": 0.003, "ring": 0.0006, "motorway": 0.0004}[kind]
    inc = rng.normal(0.0, curv_sd, n)
    # Drift is smoothed so roads curve instead of zig-zagging.
    k = 25
    inc = np.convolve(inc, np.ones(k) / np.sqrt(k), mode="same") * 0.6
    turns = np.zeros(0, dtype=np.int64)
    if kind in ("urban", "rural"):
        spacing_m = 380.0 if kind == "urban" else 1800.0
        pos = np.cumsum(rng.exponential(spacing_m / DS_M, max(4, int(n * DS_M / spacing_m) * 2 + 4)))
        turns = pos[pos < n - 1].astype(np.int64)
        inc[turns] += rng.choice([-1, 1], turns.size) * rng.uniform(
            np.radians(25), np.radians(90), turns.size
        )
    return inc, turns


def build_route(rng: np.random.Generator, name: str, home: tuple[float, float], bearing_deg: float) -> Route:
    """One outbound route from ``home`` in the rough direction ``bearing_deg``."""
    legs = ROUTE_LEGS[name]
    kinds, incs, limit, lights, signs, dips_i, dips_v = [], [], [], [], [], [], []
    offset = 0
    for j, (kind, km) in enumerate(legs):
        n = int(round(km * 1000.0 / DS_M))
        inc, turns = _leg_heading(rng, kind, n)
        incs.append(inc)
        kinds.append(np.full(n, KIND_CODE[kind], dtype=np.int8))
        lim = np.full(n, LIMIT_KMH[kind])
        if kind == "urban":
            # 30 km/h zones near schools and centres
            for _ in range(rng.poisson(km / 2.0)):
                a = rng.integers(0, n)
                lim[a : a + int(rng.uniform(200, 700) / DS_M)] = 30.0
            step = rng.exponential(480.0 / DS_M, int(km * 6) + 4)
            li = np.cumsum(step).astype(np.int64)
            lights.append(offset + li[li < n - 10])
        elif kind == "rural":
            lim[:] = rng.choice([70.0, 90.0])
            for _ in range(rng.poisson(km / 3.0)):
                a = rng.integers(0, n)
                lim[a : a + int(rng.uniform(300, 1200) / DS_M)] = 50.0  # villages
            si = np.cumsum(rng.exponential(2500.0 / DS_M, int(km) + 4)).astype(np.int64)
            signs.append(offset + si[si < n - 10])
            ri = np.cumsum(rng.exponential(3500.0 / DS_M, int(km) + 4)).astype(np.int64)
            ri = ri[ri < n - 10]
            dips_i.append(offset + ri)
            dips_v.append(rng.uniform(6.0, 8.5, ri.size))  # roundabouts 22-30 km/h
        elif kind == "ring":
            lim[:] = rng.choice([90.0, 100.0, 120.0])
        limit.append(lim / 3.6)
        # turns: slow to 15-30 km/h in town, 30-50 outside
        lo, hi = (4.5, 8.0) if kind == "urban" else (8.0, 13.0)
        dips_i.append(offset + turns)
        dips_v.append(rng.uniform(lo, hi, turns.size))
        if j > 0 and kind != legs[j - 1][0]:  # ramp or junction between road kinds
            dips_i.append(np.array([offset]))
            dips_v.append(np.array([rng.uniform(9.0, 14.0)]))
        offset += n
    inc = np.concatenate(incs)
    heading = np.radians(bearing_deg) + np.cumsum(inc)  # compass: 0 = north, clockwise
    x = np.concatenate([[0.0], np.cumsum(DS_M * np.sin(heading[:-1]))])
    y = np.concatenate([[0.0], np.cumsum(DS_M * np.cos(heading[:-1]))])
    lat = home[0] + y / M_PER_DEG_LAT
    lon = home[1] + x / M_PER_DEG_LON
    elev = elevation_m(lat, lon)
    grade = np.gradient(elev, DS_M)
    grade = np.convolve(grade, np.ones(15) / 15, mode="same")  # road beds smooth the terrain
    order = np.argsort(np.concatenate(dips_i), kind="stable")
    return Route(
        name=f"{name}:out",
        s_m=np.arange(offset) * DS_M,
        kind=np.concatenate(kinds),
        limit_mps=np.concatenate(limit),
        lat=lat,
        lon=lon,
        elev_m=elev,
        grade=np.clip(grade, -0.12, 0.12),
        heading_deg=np.degrees(heading) % 360.0,
        lights=np.concatenate(lights) if lights else np.zeros(0, np.int64),
        stop_signs=np.concatenate(signs) if signs else np.zeros(0, np.int64),
        dips_idx=np.concatenate(dips_i)[order],
        dips_mps=np.concatenate(dips_v)[order],
    )


def build_routes(rng: np.random.Generator) -> tuple[tuple[float, float], dict[str, Route]]:
    """A home in the outer ring of Brussels and its catalogue of routes, out and back."""
    r_m = rng.uniform(8_000, 13_000)
    ang = rng.uniform(0, 2 * np.pi)
    home = (CENTRE[0] + r_m * np.cos(ang) / M_PER_DEG_LAT, CENTRE[1] + r_m * np.sin(ang) / M_PER_DEG_LON)
    inward = (np.degrees(ang) + 180.0) % 360.0  # towards the centre
    routes: dict[str, Route] = {}
    for name in ROUTE_LEGS:
        for _ in range(30):
            bearing = inward + rng.uniform(-70, 70) if name in ("city", "commute_a") else rng.uniform(0, 360)
            out = build_route(rng, name, home, bearing)
            if abs(out.elev_m[-1] - out.elev_m[0]) <= MAX_NET_GRADE * out.s_m[-1]:
                break
        routes[f"{name}:out"] = out
        routes[f"{name}:back"] = out.reversed(f"{name}:back")
    return home, routes
