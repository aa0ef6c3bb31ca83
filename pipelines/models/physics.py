"""Physical plausibility of fitted coefficients, as warning checks (never blocking).

- Signs: positive for distance, aero, aux, kinetic (and kinetic_pos) and climb; negative for descent
  (and kinetic_neg, where braking regenerates).
- |B_descent| < B_climb: regeneration recovers less than climbing costs.
- Drivetrain efficiency implied by the climb coefficient. Lifting m kg by 1 m costs m·g/3.6e6 kWh at the
  wheels, so at the battery B_climb ≈ m·g/(3.6e6·η), η = m·g/(3.6e6·B_climb). the paper's review (docs/models.md) quotes the
  paper's 3.08E-3 as "η ≈ 0.66", which is the inverse ratio B_climb·3.6e6/(m·g); both are reported
  (``value`` = η by the formula, ``detail`` also gives the ratio) and the check uses the formula.
  Plausible: 0.5 ≤ η ≤ 1 (η > 1 would mean climbing costs less than its potential energy).
"""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from pipelines.vehicles import PAPER_MASS_KG, mass_of

G = 9.81
SIGNS = {
    "distance": 1,
    "aero": 1,
    "aux": 1,
    "kinetic": 1,
    "kinetic_pos": 1,
    "kinetic_neg": -1,
    "climb": 1,
    "descent": -1,
}


def physics_checks(
    coefficients: pd.DataFrame,
    *,
    mass_kg: float | Mapping[str, float] = PAPER_MASS_KG,
    eta_range: tuple[float, float] = (0.5, 1.0),
) -> pd.DataFrame:
    """One row per (fit key, check): ``check``, ``passed``, ``value``, ``detail``, ``severity`` = warn.

    ``mass_kg`` is one mass or a mapping vehicle_id → mass (``pipelines.vehicles.mass_of``: fleet fits
    weigh the fleet's mean).
    Only estimated terms of fits with status ``ok`` or ``too_few_trips`` are checked.
    """
    rows = []
    key = ["model", "year", "vehicle_id"]
    c = coefficients[coefficients["b"].notna()]
    for k, g in c.groupby(key, dropna=False, sort=False):
        b = g.set_index("term")["b"].astype(float)
        base = dict(zip(key, k, strict=True)) | {"fit_status": g["status"].iloc[0], "severity": "warn"}
        for term, sign in SIGNS.items():
            if term in b:
                rows.append(
                    base
                    | {
                        "check": f"sign_{term}",
                        "passed": bool(b[term] * sign > 0),
                        "value": float(b[term]),
                        "detail": f"expected {'positive' if sign > 0 else 'negative'}",
                    }
                )
        if "climb" in b and "descent" in b:
            rows.append(
                base
                | {
                    "check": "descent_below_climb",
                    "passed": bool(abs(b["descent"]) < b["climb"]),
                    "value": float(abs(b["descent"]) / b["climb"]) if b["climb"] else float("nan"),
                    "detail": "|B_descent| / B_climb, expected < 1",
                }
            )
        if "climb" in b:
            m = mass_of(mass_kg, base["vehicle_id"])
            potential = m * G / 3.6e6
            eta = potential / b["climb"] if b["climb"] > 0 else float("nan")
            ratio = b["climb"] / potential
            rows.append(
                base
                | {
                    "check": "climb_efficiency",
                    "passed": bool(eta_range[0] <= eta <= eta_range[1]),
                    "value": float(eta),
                    "detail": f"η = m·g/(3.6e6·B_climb) with m = {m:.0f} kg, expected in {eta_range}; "
                    f"B_climb·3.6e6/(m·g) = {ratio:.2f}",
                }
            )
    return pd.DataFrame(rows)
