"""Day planning: who drives where and when, several trips a day.

A day is a list of planned trips in order. The first trip of an outing has a wished departure
clock time; the trip back leaves a parking time after the arrival (known only once driven). The
simulator moves any departure that would come too early so that the car is always parked for at
least ``MIN_PARK_S`` between trips: that is what makes the trip rule in docs/simulator.md hold.

Rates are tuned so the defaults reproduce the paper's use: about 573 driving days out of 730 and
23 700 km over 2013-2014 (about 41 km per driving day).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date

import numpy as np

from pipelines.simulate.drivers import Driver

MIN_PARK_S = 15 * 60  # the car is always parked (logger asleep) at least this long between trips
P_DRIVE_WEEKDAY = 0.875
P_DRIVE_WEEKEND = 0.67
P_DRIVE_HOLIDAY_FACTOR = 0.45
ERRANDS = ("shop", "school", "city", "sport", "rural")
ERRAND_P = (0.32, 0.16, 0.18, 0.17, 0.17)
OUTINGS = ("shop", "city", "rural", "sport", "long")
OUTING_P = (0.28, 0.22, 0.22, 0.14, 0.14)


@dataclass(frozen=True)
class PlannedTrip:
    """One trip of a day's plan."""

    route: str  # key into the route catalogue, e.g. "shop:out"
    driver: int
    dest_home: bool  # arriving home (plug-in habit applies) or elsewhere
    depart_h: float | None = None  # wished local departure, hours after the day's midnight
    after_min: float = 0.0  # else: minutes after the previous arrival
    car_on_stops_s: list[float] = field(default_factory=list)


def is_holiday(d: date) -> bool:
    """Christmas week and the first half of August: the car is used less."""
    return (d.month == 12 and d.day >= 23) or (d.month == 1 and d.day <= 2) or (d.month == 8 and d.day <= 16)


def _car_on_stops(rng: np.random.Generator, p: float) -> list[float]:
    """Stops of 1-10 minutes with the car on inside a trip (drop-off, parcel, bakery)."""
    return [float(rng.uniform(60.0, 600.0))] if rng.random() < p else []


def _pair(
    rng: np.random.Generator, name: str, driver: int, depart_h: float, park_min: float, stop_p: float = 0.12
) -> list[PlannedTrip]:
    out = PlannedTrip(
        f"{name}:out", driver, False, depart_h=depart_h, car_on_stops_s=_car_on_stops(rng, stop_p)
    )
    back = PlannedTrip(
        f"{name}:back", driver, True, after_min=park_min, car_on_stops_s=_car_on_stops(rng, stop_p)
    )
    return [out, back]


def plan_day(rng: np.random.Generator, d: date, drivers: list[Driver]) -> list[PlannedTrip]:
    """The trips of one local day (empty when the car stays home)."""
    weekday = d.weekday() < 5
    p_drive = P_DRIVE_WEEKDAY if weekday else P_DRIVE_WEEKEND
    if is_holiday(d):
        p_drive *= P_DRIVE_HOLIDAY_FACTOR
    if rng.random() >= p_drive:
        return []
    share = np.array([dr.share for dr in drivers])
    drv = int(rng.choice(len(drivers), p=share / share.sum()))
    plan: list[PlannedTrip] = []
    if weekday and not is_holiday(d) and rng.random() < 0.62:
        commute = drivers[drv].commute
        dep = float(np.clip(rng.normal(7.9, 0.55), 6.3, 9.6))
        work_h = float(rng.uniform(7.5, 9.8))
        plan += _pair(rng, commute, drv, dep, work_h * 60.0, stop_p=0.2)
        if rng.random() < 0.4:
            name = str(rng.choice(ERRANDS, p=ERRAND_P))
            plan += _pair(rng, name, drv, float(rng.uniform(19.0, 21.0)), float(rng.uniform(15, 80)))
    else:
        n_out = 1 + rng.poisson(0.8 if weekday else 0.6)
        hours = np.sort(rng.uniform(8.5, 19.5, n_out))
        for h in hours:
            pool, p = (ERRANDS, ERRAND_P) if weekday else (OUTINGS, OUTING_P)
            name = str(rng.choice(pool, p=p))
            park = float(rng.uniform(20, 90) if name != "long" else rng.uniform(90, 300))
            who = drv if rng.random() < 0.7 else int(rng.choice(len(drivers), p=share / share.sum()))
            plan += _pair(rng, name, who, float(h), park)
    if rng.random() < 0.045:
        # An evening visit with the way home after 23:00: the trip crosses midnight.
        name = str(rng.choice(["city", "rural", "sport"]))
        out, back = _pair(rng, name, drv, float(rng.uniform(20.0, 21.0)), 0.0)
        back_dep = float(rng.uniform(23.25, 23.9))
        plan += [
            out,
            PlannedTrip(back.route, drv, True, depart_h=back_dep, car_on_stops_s=back.car_on_stops_s),
        ]
    return plan
