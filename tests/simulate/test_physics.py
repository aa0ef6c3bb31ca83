"""Vehicle and battery physics against leaf-physics.md."""

from __future__ import annotations

import numpy as np
import pytest

from pipelines.simulate import battery
from pipelines.simulate.vehicle import VehicleParams, power_flow, regen_efficiency


@pytest.mark.parametrize(("kmh", "lo", "hi"), [(50, 80, 95), (90, 140, 155), (120, 200, 230)])
def test_steady_speed_consumption_on_the_flat(kmh: float, lo: float, hi: float) -> None:
    """Battery-side Wh/km at a steady speed, flat, no HVAC, within the published ranges."""
    p = VehicleParams(vehicle_id="t")
    v = np.full(600, kmh / 3.6)
    flow = power_flow(p, v, np.zeros_like(v), np.zeros_like(v), np.full(v.size, 4e4))
    pw = flow.motor_elec_w + p.base_aux_kw * 1000.0
    ocv = battery.ocv_v(np.full(v.size, 60.0))
    cur = battery.current_a(pw, ocv, np.full(v.size, p.r_pack_ohm))
    volt = ocv - p.r_pack_ohm * cur
    wh_per_km = float(np.sum(volt * cur) / 3600.0 / (np.sum(v) / 1000.0))
    assert lo <= wh_per_km <= hi


def test_regen_efficiency_matches_the_formula() -> None:
    assert regen_efficiency(np.array([0.1]))[0] == pytest.approx(0.66, abs=0.01)
    assert regen_efficiency(np.array([0.5]))[0] == pytest.approx(0.92, abs=0.01)


def test_regen_is_capped_and_fades_at_low_speed() -> None:
    p = VehicleParams(vehicle_id="t")
    v = np.array([3.0, 1.5, 20.0, 20.0]) / 3.6 * np.array([1, 1, 3.6, 3.6])
    a = np.array([-1.5, -1.5, -2.0, -2.0])
    cap = np.array([5e4, 5e4, 5e4, 8e3])
    flow = power_flow(p, v, a, np.zeros(4), cap)
    assert flow.motor_elec_w[1] == 0.0  # 1.5 m/s = 5.4 km/h: below the fade
    assert flow.motor_elec_w[2] < -8e3  # hard braking at 72 km/h regenerates a lot
    assert flow.motor_elec_w[3] == pytest.approx(-8e3)  # ... but never beyond the cap
    assert np.all(flow.friction_w >= 0) and np.all(flow.drivetrain_loss_w >= -1e-9)
    # quadrant II: slowing on a steep climb still draws power
    climb = power_flow(p, np.array([15.0]), np.array([-0.3]), np.array([0.08]), np.array([5e4]))
    assert climb.motor_elec_w[0] > 0


def test_battery_voltage_sags_under_load_and_conserves_power() -> None:
    ocv = battery.ocv_v(np.array([50.0, 50.0, 50.0]))
    pw = np.array([6e4, 0.0, -3e4])
    cur = battery.current_a(pw, ocv, np.full(3, 0.1))
    volt = ocv - 0.1 * cur
    assert np.allclose(volt * cur, pw)
    assert volt[0] < ocv[0] and volt[1] == ocv[1] and volt[2] > ocv[2]
    assert 355 < ocv[0] < 370 and battery.ocv_v(100.0) > 390 and battery.ocv_v(2.0) < 320


def test_charge_limit_falls_when_cold_or_full() -> None:
    warm = battery.charge_cap_kw(42.0, np.array(51.0), np.array(12.0))
    cold_full = battery.charge_cap_kw(42.0, np.array(75.0), np.array(3.0))
    assert 12.0 <= warm <= 24.0  # real: 16.5 kW at 51 % and 12 °C
    assert 3.0 <= cold_full <= 8.0  # real: 4.5-5 kW at 3 °C and 75 %
    assert battery.charge_cap_kw(42.0, np.array(100.0), np.array(25.0)) == 0.0
