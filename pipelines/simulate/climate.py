"""Cabin climate: the resistive heater with its warm-up transient, air conditioning, the fan.

Heating demand grows with (setpoint - ambient). After a cold soak the PTC heater runs near its
maximum (5-5.5 kW) while it warms the cabin, decaying over several minutes to a steady 2-3 kW in
cold weather; that transient is what the paper's constant term absorbs. A heat pump delivers the
same heat for a fraction of the electric power (COP falling in frost). Air conditioning in heat: a
pull-down peak, then a steady few hundred W to 2 kW. Whether the climate is on at all is decided per
trip from the weather and the driver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipelines.simulate.drivers import Driver
from pipelines.simulate.vehicle import VehicleParams

WARMUP_TAU_S = 420.0
PULLDOWN_TAU_S = 300.0
FAN_W = 150.0


@dataclass(frozen=True)
class ClimateTrace:
    """Per-sample climate state and electric power."""

    on: np.ndarray  # bool
    hvac_w: np.ndarray  # total electric power of the climate system
    heater_w: np.ndarray  # heater part (what 0x54F estimates)
    ac: np.ndarray  # bool: compressor on
    defrost: np.ndarray  # bool: rear defrost on


def climate_wanted(rng: np.random.Generator, driver: Driver, ambient_c: float) -> bool:
    """Whether the driver switches the climate on for this trip."""
    need = np.clip((abs(ambient_c - 17.0) - 2.0) / 7.0, 0.0, 1.0)  # 0 in mild weather, 1 in frost/heat
    p = driver.climate_propensity * (0.15 + 0.85 * need)
    return bool(rng.random() < p)


def heat_pump_cop(ambient_c: np.ndarray) -> np.ndarray:
    """Coefficient of performance of a cabin heat pump against ambient temperature."""
    return np.clip(1.6 + 0.07 * (ambient_c + 5.0), 1.2, 3.0)


def climate_trace(
    p: VehicleParams,
    driver: Driver,
    on: bool,
    ambient_c: np.ndarray,
    t_since_on_s: np.ndarray,
    soak: float,
) -> ClimateTrace:
    """Climate power over a key-on session.

    ``soak`` in [0, 1]: how completely the cabin has cooled (heated) to ambient since the last use
    (1 after hours parked, near 0 after a short stop).
    """
    n = ambient_c.size
    zeros = np.zeros(n)
    if not on:
        f = np.zeros(n, dtype=bool)
        return ClimateTrace(on=f, hvac_w=zeros, heater_w=zeros, ac=f, defrost=f)
    sp = driver.setpoint_c
    deficit = sp - ambient_c  # > 0 needs heat
    heat_steady = np.clip(120.0 * deficit + 300.0, 0.0, 3000.0) * (deficit > 4.0)
    cold = np.clip(deficit / 16.0, 0.0, 1.0) * soak
    max_w = p.heater_max_kw * 1000.0
    heat = heat_steady + (max_w - heat_steady) * cold * np.exp(-t_since_on_s / WARMUP_TAU_S)
    heat = np.where(deficit > 4.0, np.minimum(heat, max_w), 0.0)
    if p.heater == "heat_pump":
        heat = heat / heat_pump_cop(ambient_c)
    excess = ambient_c - 22.0  # > 0 needs cooling
    ac_on = excess > 0.0
    ac_w = np.clip(250.0 + 110.0 * excess, 0.0, p.ac_max_kw * 1000.0 * 0.7)
    ac_w = ac_w + 0.3 * p.ac_max_kw * 1000.0 * soak * np.exp(-t_since_on_s / PULLDOWN_TAU_S)
    ac_w = np.where(ac_on, np.minimum(ac_w, p.ac_max_kw * 1000.0), 0.0)
    total = FAN_W + heat + ac_w
    defrost = (ambient_c < 5.0) & (t_since_on_s < 600.0)
    return ClimateTrace(
        on=np.ones(n, dtype=bool),
        hvac_w=total + 120.0 * defrost,
        heater_w=heat,
        ac=ac_on,
        defrost=defrost,
    )
