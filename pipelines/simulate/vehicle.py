"""Vehicle parameters and the power flow from the wheels to the battery terminals.

Road load is the paper's Eq. 1 in power form (leaf-physics.md):

    P_wheel = [ (m + m_f)·a + m·g·cosθ·f(v) + ½·ρ·C_D·A·v² + m·g·sinθ ] · v

Traction (P_wheel >= 0): the motor supplies P_wheel / (η_driveline·η_motor).
Braking (P_wheel < 0, classified by the sign of wheel power, not of acceleration): the motor takes
the share η_blend·η_rb, η_rb = exp(-0.0411/|a_b|), of the braking power, fading to zero below
7-12 km/h (η_blend about 0.95: the blended brakes leave part of every stop to friction) and
limited by the regenerative torque of the motor (power at most T·ω); the battery
receives that share times η_driveline·η_motor, capped by the pack's charge-power limit; the friction
brakes take the rest. a_b is the braking demand expressed as a deceleration, |P_wheel|/(m·v), so that
holding speed down a hill (a ≈ 0, quadrant IV) still regenerates like a gentle brake.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

G = 9.81
RHO_AIR = 1.2256  # kg/m³ (VT-CPEM)
MOTOR_FRACTION = np.array([0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0])
MOTOR_EFFICIENCY = np.array([0.84, 0.86, 0.88, 0.90, 0.91, 0.92, 0.94, 0.95, 0.95, 0.94, 0.93])
REGEN_FADE_KMH = (7.0, 12.0)  # no regen below the first, full above the second


@dataclass(frozen=True)
class VehicleParams:
    """One vehicle's physical parameters (a row of ``vehicles.parquet``)."""

    vehicle_id: str
    mass_kg: float = 1700.0  # as driven (paper)
    rot_inertia_frac: float = 0.04  # m_f / m
    cd_a_m2: float = 0.70
    rakha_cr: float = 1.5  # rolling resistance C_r (Rakha): f = C_r/1000·(c1·V + c2)
    rakha_c1: float = 0.0328
    rakha_c2: float = 4.575
    eta_driveline: float = 0.95
    motor_kw: float = 80.0
    base_aux_kw: float = 0.35  # 12 V systems and DC-DC while the car is on
    heater: str = "ptc"  # "ptc" (2011-12 resistive) or "heat_pump"
    heater_max_kw: float = 5.5
    ac_max_kw: float = 2.5
    capacity_kwh: float = 24.0
    capacity_ah: float = 66.2
    soh_pct: float = 100.0
    r_pack_ohm: float = 0.095
    regen_max_kw: float = 42.0  # the paper's data peak near 40 kW
    regen_torque_nm: float = 70.0  # motor braking torque limit in regeneration (gentle, as a ZE0 in D)
    wheel_radius_m: float = 0.316
    final_drive: float = 7.94
    regen_blend: float = 0.95  # the 2011-12 blended brakes always leave part of a stop to friction
    discharge_max_kw: float = 90.0
    charger_kw: float = 3.3  # on-board charger (wall side)
    charge_target_pct: float = 100.0  # 80 = "long life" mode
    gids_new: float = 281.0

    def row(self) -> dict[str, object]:
        return asdict(self)


def rolling_coeff(p: VehicleParams, v_mps: np.ndarray) -> np.ndarray:
    """Rakha's speed-dependent rolling resistance coefficient (0.0097 at 30 km/h for C_r 1.75)."""
    return p.rakha_cr / 1000.0 * (p.rakha_c1 * v_mps * 3.6 + p.rakha_c2)


def wheel_power_w(
    p: VehicleParams, v_mps: np.ndarray, a_mps2: np.ndarray, sin_theta: np.ndarray
) -> np.ndarray:
    """Tractive power at the wheels (W), paper Eq. 1 times v; zero at standstill."""
    cos_theta = np.sqrt(1.0 - sin_theta**2)
    force = (
        p.mass_kg * (1.0 + p.rot_inertia_frac) * a_mps2
        + p.mass_kg * G * cos_theta * rolling_coeff(p, v_mps)
        + 0.5 * RHO_AIR * p.cd_a_m2 * v_mps**2
        + p.mass_kg * G * sin_theta
    )
    return np.where(v_mps > 0.0, force * v_mps, 0.0)


def motor_efficiency(p: VehicleParams, mech_w: np.ndarray) -> np.ndarray:
    """Motor efficiency from the map against the output fraction |P_mech| / P_rated."""
    frac = np.abs(mech_w) / (p.motor_kw * 1000.0)
    return np.interp(frac, MOTOR_FRACTION, MOTOR_EFFICIENCY)


def regen_efficiency(braking_decel_mps2: np.ndarray) -> np.ndarray:
    """Share of braking power the motor takes: exp(-0.0411/|a|) (0.66 at 0.1 m/s², 0.92 at 0.5)."""
    a = np.maximum(np.abs(braking_decel_mps2), 1e-6)
    return np.exp(-0.0411 / a)


def regen_fade(v_mps: np.ndarray) -> np.ndarray:
    """Regeneration fades to zero at low speed (the motor cannot brake to a stop)."""
    lo, hi = REGEN_FADE_KMH
    return np.clip((v_mps * 3.6 - lo) / (hi - lo), 0.0, 1.0)


@dataclass(frozen=True)
class PowerFlow:
    """Per-sample powers (W). Battery-side electric power of the drive: ``motor_elec_w``."""

    wheel_w: np.ndarray  # road-load power at the wheels (Eq. 1), both signs
    wheel_motor_w: np.ndarray  # the part of it the motor handles (traction, or regen braking)
    motor_elec_w: np.ndarray  # electric power into the inverter, + = drawn, - = regenerated
    friction_w: np.ndarray  # braking power dissipated in the friction brakes, >= 0

    @property
    def drivetrain_loss_w(self) -> np.ndarray:
        """Motor and driveline losses, >= 0 (electric minus mechanical in both directions)."""
        return self.motor_elec_w - self.wheel_motor_w


def power_flow(
    p: VehicleParams,
    v_mps: np.ndarray,
    a_mps2: np.ndarray,
    sin_theta: np.ndarray,
    regen_cap_w: np.ndarray,
) -> PowerFlow:
    """Wheel power to electric power with the efficiency map, regeneration and its cap."""
    pw = wheel_power_w(p, v_mps, a_mps2, sin_theta)
    trac = pw >= 0.0
    # Traction: mechanical at the motor shaft = wheel / driveline.
    shaft_t = np.where(trac, pw / p.eta_driveline, 0.0)
    elec_t = shaft_t / motor_efficiency(p, shaft_t)
    # Braking: demand as an equivalent deceleration, share taken by the motor.
    brake_w = np.where(trac, 0.0, -pw)
    decel = brake_w / (p.mass_kg * np.maximum(v_mps, 0.1))
    motor_brake_w = brake_w * p.regen_blend * regen_efficiency(decel) * regen_fade(v_mps)
    # Regenerative braking torque is limited, so regen power is at most T·ω at the motor shaft.
    omega = v_mps / p.wheel_radius_m * p.final_drive
    motor_brake_w = np.minimum(motor_brake_w, p.regen_torque_nm * omega / p.eta_driveline)
    shaft_r = motor_brake_w * p.eta_driveline
    elec_r = shaft_r * motor_efficiency(p, shaft_r)
    # The pack's charge-power limit caps what reaches the battery; the excess goes to friction.
    capped = np.minimum(elec_r, np.maximum(regen_cap_w, 0.0))
    scale = np.divide(capped, elec_r, out=np.ones_like(elec_r), where=elec_r > 0)
    motor_brake_w = motor_brake_w * scale
    elec = np.where(trac, elec_t, -capped)
    wheel_motor = np.where(trac, pw, -motor_brake_w)
    return PowerFlow(
        wheel_w=pw, wheel_motor_w=wheel_motor, motor_elec_w=elec, friction_w=brake_w - motor_brake_w
    )


def fleet_params(rng: np.random.Generator, n: int) -> list[VehicleParams]:
    """The paper's car first (``leaf01`` with nominal values), then a realistic spread."""
    out = [VehicleParams(vehicle_id="leaf01")]
    for i in range(1, n):
        heat_pump = rng.random() < 0.35  # AZE0-style cars with a heat pump
        soh = float(rng.uniform(78.0, 100.0))
        out.append(
            VehicleParams(
                vehicle_id=f"leaf{i + 1:02d}",
                mass_kg=float(rng.uniform(1600.0, 1800.0)),
                rot_inertia_frac=float(rng.uniform(0.03, 0.05)),
                cd_a_m2=float(rng.uniform(0.65, 0.87)),
                rakha_cr=float(rng.uniform(1.3, 1.9)),  # tyres and pressure
                eta_driveline=float(rng.uniform(0.92, 0.98)),
                base_aux_kw=float(rng.uniform(0.25, 0.7)),
                heater="heat_pump" if heat_pump else "ptc",
                heater_max_kw=float(rng.uniform(3.0, 4.0) if heat_pump else rng.uniform(5.0, 5.5)),
                ac_max_kw=float(rng.uniform(2.0, 3.0)),
                soh_pct=soh,
                capacity_ah=66.2 * soh / 100.0,
                capacity_kwh=24.0 * soh / 100.0,
                r_pack_ohm=float(rng.uniform(0.08, 0.10) * (1.0 + (100.0 - soh) / 60.0)),
                charge_target_pct=float(rng.choice([80.0, 100.0])),
            )
        )
    return out
