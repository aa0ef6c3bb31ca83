"""The people who share the car: up to 10 drivers with their own style.

Style means how hard they accelerate and brake, how fast they drive relative to the traffic, how
readily they switch the climate on, the cabin temperature they want, whether they pre-heat or
pre-cool the car before leaving, and whether they plug in on arriving home.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Driver:
    """One driver's habits."""

    name: str
    share: float  # share of the days this driver has the car
    speed_factor: float  # cruising speed relative to the traffic
    accel_mps2: float  # typical launch acceleration
    decel_mps2: float  # typical braking deceleration
    climate_propensity: float  # 0..1, readiness to use heating/AC
    setpoint_c: float  # wanted cabin temperature
    precond_prob: float  # probability of standing with the climate on before leaving
    commute: str  # the commute route this driver uses
    charge_habit: float  # probability of plugging in on arriving home with a part-full pack


def make_drivers(rng: np.random.Generator, n: int = 10) -> list[Driver]:
    """``n`` drivers; the first few use the car most (a household plus occasional colleagues)."""
    raw_share = 1.0 / (np.arange(n) + 1.0) ** 1.1
    share = raw_share / raw_share.sum()
    drivers = []
    for i in range(n):
        calm = rng.beta(2.5, 2.5)  # 0 = sporty, 1 = calm; style traits move together
        drivers.append(
            Driver(
                name=f"driver{i + 1:02d}",
                share=float(share[i]),
                speed_factor=float(np.clip(1.06 - 0.12 * calm + rng.normal(0, 0.02), 0.9, 1.1)),
                accel_mps2=float(np.clip(1.9 - 1.0 * calm + rng.normal(0, 0.1), 0.8, 2.2)),
                decel_mps2=float(np.clip(2.0 - 0.9 * calm + rng.normal(0, 0.1), 0.9, 2.4)),
                climate_propensity=float(rng.uniform(0.35, 1.0)),
                setpoint_c=float(rng.uniform(19.0, 23.0)),
                precond_prob=float(rng.choice([0.0, 0.1, 0.3, 0.6], p=[0.35, 0.3, 0.2, 0.15])),
                commute=str(rng.choice(["commute_a", "commute_b"], p=[0.6, 0.4])),
                charge_habit=float(rng.uniform(0.3, 0.9)),
            )
        )
    return drivers
