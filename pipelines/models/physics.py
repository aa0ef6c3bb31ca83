"""Physical plausibility of fitted coefficients, as warning checks (never blocking).

- Signs: positive for distance, aero, aux, kinetic (and kinetic_pos) and climb; negative for descent
  (and kinetic_neg, where braking regenerates).
- |B_descent| < B_climb: regeneration recovers less than climbing costs.
- The climb, as physics: lifting m kg by 1 m costs m·g/3.6e6 kWh at the wheels. The check tests the
  *net* slope (B_climb − B_descent)/2, the energy per metre of net elevation gain, against m·g/3.6e6:
  its ratio must lie in ``net_range`` (0.8-1.3: above 1 the drivetrain's losses, below it what a
  recovered descent returns of a climb). B_climb alone fails even on the truth, because climb and
  descent trade off in the fit (the simulator's true grade energy gives B_climb 4.42E-3 with
  B_descent −4.03E-3: η = m·g/(3.6e6·B_climb) = 1.05 > 1), while the net slope of the truth is 0.91×.
  The old η is kept in ``detail``.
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
    "duration": 1,
    "warmup": 1,
    "warmup_heat": 1,
    "warmup_cool": 1,
    "regen_cap": 1,
    "heating": 1,
    "cooling": 1,
    "net_elevation": 1,
    "hilliness": 1,
}


def physics_checks(
    coefficients: pd.DataFrame,
    *,
    mass_kg: float | Mapping[str, float] = PAPER_MASS_KG,
    net_range: tuple[float, float] = (0.8, 1.3),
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
        net, what, eta = None, "", float("nan")
        m = mass_of(mass_kg, base["vehicle_id"])
        potential = m * G / 3.6e6
        if "climb" in b and "descent" in b:
            net = (b["climb"] - b["descent"]) / 2.0
            what = "net slope (B_climb − B_descent)/2"
            eta = potential / b["climb"] if b["climb"] > 0 else float("nan")
        elif "net_elevation" in b:
            # The net + hilliness form: its net coefficient is the net slope itself.
            net, what = b["net_elevation"], "net slope B_net_elevation"
        if net is not None:
            ratio = net / potential
            rows.append(
                base
                | {
                    "check": "climb_efficiency",
                    "passed": bool(net_range[0] <= ratio <= net_range[1]),
                    "value": float(ratio),
                    "detail": f"{what} = {net:.2E} kWh/m over m·g/3.6e6 = "
                    f"{potential:.2E} (m = {m:.0f} kg), expected in {net_range}; "
                    f"η = m·g/(3.6e6·B_climb) = {eta:.2f}",
                }
            )
    return pd.DataFrame(rows)
