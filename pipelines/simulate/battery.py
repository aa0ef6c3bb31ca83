"""The traction battery: open-circuit voltage against SOC, internal resistance, power limits.

Terminal voltage V = OCV(SOC) - R·I with I (+ = discharge) solved from the demanded terminal power
P = V·I = OCV·I - R·I², the root that tends to P/OCV at low power:

    I = 2P / (OCV + sqrt(OCV² - 4RP))

so current and voltage move as a real pack's do (voltage sags under load and rises in regen), and
V·I equals the demanded power exactly. The internal loss R·I² is heat inside the pack: the chemical
energy drawn is ∫OCV·I = ∫V·I + ∫R·I².
"""

from __future__ import annotations

import numpy as np

SOC_PTS = np.array([0.0, 5, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100])
OCV_PTS = np.array([290.0, 318, 330, 345, 353, 359, 365, 371, 378, 384, 389, 394])
PACK_HEAT_CAPACITY_J_PER_K = 2.9e5  # about 294 kg of pack


def ocv_v(soc_pct: np.ndarray | float) -> np.ndarray:
    """Open-circuit voltage (V) of the 96-cell pack at a SOC (%): 300 V near empty, 394 V full."""
    return np.interp(soc_pct, SOC_PTS, OCV_PTS)


def resistance_ohm(r25: float, t_pack_c: np.ndarray | float) -> np.ndarray:
    """Pack resistance, higher when cold (about +2.5 %/K below 25 °C)."""
    return r25 * np.clip(1.0 + 0.025 * (25.0 - np.asarray(t_pack_c)), 0.85, 2.5)


def current_a(power_w: np.ndarray, ocv: np.ndarray, r_ohm: np.ndarray) -> np.ndarray:
    """Pack current (A, + = discharge) that delivers ``power_w`` at the terminals."""
    disc = np.maximum(ocv**2 - 4.0 * r_ohm * power_w, 0.0)
    return 2.0 * power_w / (ocv + np.sqrt(disc))


def charge_cap_kw(max_kw: float, soc_pct: np.ndarray, t_pack_c: np.ndarray) -> np.ndarray:
    """Charge (regen) power limit, kW: falls when the pack is cold or full.

    About 40 kW warm and half full, 15-20 kW at 12 °C, 5 kW at 3 °C and 75 %, zero at 100 %.
    """
    f_t = np.clip((np.asarray(t_pack_c) + 2.0) / 30.0, 0.1, 1.0)
    f_soc = np.clip((100.0 - np.asarray(soc_pct)) / 30.0, 0.0, 1.0)
    return max_kw * f_t * f_soc


def discharge_cap_kw(max_kw: float, soc_pct: np.ndarray, t_pack_c: np.ndarray) -> np.ndarray:
    """Discharge power limit, kW: full above about 20 % SOC and 0 °C, less when empty or cold."""
    f_t = np.clip((np.asarray(t_pack_c) + 20.0) / 25.0, 0.3, 1.0)
    f_soc = np.clip(np.asarray(soc_pct) / 20.0, 0.1, 1.0)
    return max_kw * f_t * f_soc


def soc_track(soc0: float, current: np.ndarray, capacity_ah: float, dt_s: float = 1.0) -> np.ndarray:
    """SOC (%) at the start of each sample by Coulomb counting."""
    used_ah = (np.cumsum(current) - current) * dt_s / 3600.0
    return soc0 - 100.0 * used_ah / capacity_ah


def pack_temperature(t0: float, current: np.ndarray, r_ohm: np.ndarray, dt_s: float = 1.0) -> np.ndarray:
    """Pack temperature warming by its own I²R heat (the Leaf pack has no active cooling)."""
    heat = np.cumsum(current**2 * r_ohm) * dt_s
    return t0 + heat / PACK_HEAT_CAPACITY_J_PER_K
