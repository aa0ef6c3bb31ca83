"""Which terms the extended model keeps: each scored leak-free by the pipeline's own validation.

The evidence table of docs/models.md ("The extended model") comes from :func:`term_evidence`: the
paper's hybrid, then the extended model's additions one at a time in the order of
:data:`STEPS`, then the extended model without each of its terms. Every variant goes through
:func:`pipelines.models.api.fit_all` exactly as the published models do (screening in every training
set, the residual-blind test sets shared by every variant, year-ahead and year-back, or
leave-one-trip-out below 100 trips), so the figures compare with the ``accuracy`` table's.
A term is kept when dropping it makes the out-of-sample error worse (:func:`kept_terms`).
"""

from __future__ import annotations

from typing import Any

import pandas as pd

from pipelines.models.api import fit_all
from pipelines.models.physics import physics_checks
from pipelines.models.terms import EXTENDED_TERMS, MODEL_TERMS, variant_model

_HYBRID = MODEL_TERMS["hybrid"]
_NO_AUX = tuple(t for t in _HYBRID if t != "aux")
# (label, terms): the hybrid, then one addition per row, ending at the extended model. The warm-up as
# the issue proposed it (soak × |20 − T| × hvac) is scored too; its split form replaced it.
_WARM = ("warmup_heat", "warmup_cool")
STEPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("paper hybrid", _HYBRID),
    ("+ duration", (*_HYBRID, "duration")),
    ("+ warm-up ln(1 + park_h)·|20 − T|·hvac", (*_HYBRID, "duration", "warmup")),
    ("warm-up as ln(1 + park_h)·hvac, heating and cooling apart, instead", (*_HYBRID, "duration", *_WARM)),
    ("+ regen cap", (*_HYBRID, "duration", *_WARM, "regen_cap")),
    (
        "+ heating, cooling hinges in place of aux",
        (*_NO_AUX, "duration", *_WARM, "regen_cap", "heating", "cooling"),
    ),
    (
        "+ heating below 5 °C (a second hinge)",
        (*_NO_AUX, "duration", *_WARM, "regen_cap", "heating", "heating_cold", "cooling"),
    ),
    ("= extended: net elevation + hilliness in place of climb, descent", EXTENDED_TERMS),
)
# The out-of-sample methods an evidence row reports, in this order, where the data has them.
METHODS = ("year_ahead", "year_back", "loto", "kfold")


def score_variant(
    terms: tuple[str, ...], trips: Any, segments: Any, *, mass_kg: Any, kfolds: int, decisions: Any = None
) -> dict[str, float]:
    """MAPE and WAPE per out-of-sample method, and the net climb slope ratio, of one variant."""
    with variant_model("variant", ("constant", *(t for t in terms if t != "constant"))) as name:
        out = fit_all(
            trips,
            segments,
            decisions,
            run_id="evidence",
            code_version="evidence",
            models=(name,),
            vehicles=False,
            kfolds=kfolds,
        )
        checks = physics_checks(out.coefficients, mass_kg=mass_kg)
    row: dict[str, float] = {}
    acc = out.accuracy
    if len(acc):
        acc = acc[acc["subset"] == "all"].set_index("method")
        for method in METHODS:
            if method in acc.index:
                row[f"mape_{method}"] = float(acc.loc[method, "mape_pct"])
                row[f"wape_{method}"] = float(acc.loc[method, "wape_pct"])
    if len(checks):
        net = checks[(checks["check"] == "climb_efficiency") & checks["year"].isna()]
        if len(net):
            row["net_slope_ratio"] = float(net["value"].iloc[0])
    dropped = out.fits.loc[out.fits["year"].isna(), "dropped_terms"]
    row["dropped"] = str(dropped.iloc[0] or "") if len(dropped) else ""
    return row


def term_evidence(
    trips: Any, segments: Any = None, *, mass_kg: Any = 1700.0, kfolds: int = 5, decisions: Any = None
) -> pd.DataFrame:
    """One row per variant: the :data:`STEPS`, then ``extended − <term>`` for each extended term.

    Columns ``variant``, ``mape_<method>`` / ``wape_<method>`` for the methods the data has, the
    all-years fleet fit's ``net_slope_ratio`` ((B_climb − B_descent)/2 or B_net_elevation over
    m·g/3.6e6) and the terms the fit ``dropped`` as constant in the data.
    """
    rows = []
    variants = [
        *STEPS,
        *((f"extended − {t}", tuple(x for x in EXTENDED_TERMS if x != t)) for t in EXTENDED_TERMS[1:]),
    ]
    for label, terms in variants:
        score = score_variant(terms, trips, segments, mass_kg=mass_kg, kfolds=kfolds, decisions=decisions)
        rows.append({"variant": label, **score})
    return pd.DataFrame(rows)


def kept_terms(evidence: pd.DataFrame, metric: str) -> dict[str, float]:
    """Per extended term, how much ``metric`` (e.g. ``wape_loto``) worsens when it is dropped.

    Positive: the term helps out of sample (the extended model without it is worse); a term the data
    holds constant (dropped by the fit) gives 0.
    """
    full = evidence.loc[evidence["variant"] == STEPS[-1][0], metric].iloc[0]
    out = {}
    for t in EXTENDED_TERMS[1:]:
        row = evidence.loc[evidence["variant"] == f"extended − {t}", metric]
        out[t] = float(row.iloc[0] - full) if len(row) else float("nan")
    return out
