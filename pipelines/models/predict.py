"""Trip energy predictions and prediction intervals, from what the ``fits`` table publishes.

One function, :func:`predict_energy`, holds the math; :func:`predict_from_fit` feeds it a published fit
row. The ``predictions`` table is built through :func:`predict_from_fit` on the serialised fit, so a later
``ev-energy predict`` on the same fit row reproduces it exactly.

A trip's micro prediction is the sum of its segments' predictions, i.e. the summed design row times the
coefficients. Its residual variance is not k·σ²: segment errors within a trip are correlated (warm-up,
driver, traffic, integration error). With an exchangeable within-trip correlation ρ,
Var(Σ e) = σ²·(k + k(k−1)·ρ), and the coefficient covariance used is the trip-clustered one.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from pipelines.models.terms import trip_design


def predict_energy(
    x: np.ndarray,
    params: np.ndarray,
    cov: np.ndarray,
    sigma2: float,
    df: float,
    *,
    n_segments: np.ndarray | float = 1.0,
    rho: float = 0.0,
    trip_var: Mapping[str, float] | None = None,
    level: float = 0.99,
) -> pd.DataFrame:
    """Predicted energy and its ``level`` prediction interval for rows of a (summed) design matrix.

    Args:
        x: design rows (n, p) in the order of ``params``; for micro models, a trip's segment rows summed
            (the constant column then holds the number of segments).
        params, cov: coefficients and the covariance to propagate (classical, or clustered for micro).
        sigma2: residual variance of one fitted row (trip or segment); df: degrees of freedom for t.
        n_segments: segments per trip (1 for macro/hybrid); rho: within-trip error correlation.
        trip_var: ``{"tau2", "per_segment", "pair"}`` of a micro fit; when given it replaces σ² and ρ.
        level: two-sided coverage of the interval.

    Returns:
        DataFrame with ``predicted``, ``se_mean``, ``se_pred``, ``lower``, ``upper``.
    """
    x = np.atleast_2d(np.asarray(x, float))
    k = np.broadcast_to(np.asarray(n_segments, float), (x.shape[0],))
    mean = x @ np.asarray(params, float)
    var_mean = np.einsum("ij,jk,ik->i", x, np.asarray(cov, float), x)
    if trip_var is not None:
        var_resid = trip_var["tau2"] + trip_var["per_segment"] * k + trip_var["pair"] * k * (k - 1.0)
    else:
        var_resid = sigma2 * (k + k * (k - 1.0) * rho)
    se_pred = np.sqrt(var_mean + var_resid)
    t = float(stats.t.ppf(0.5 + level / 2.0, df))
    return pd.DataFrame(
        {
            "predicted": mean,
            "se_mean": np.sqrt(var_mean),
            "se_pred": se_pred,
            "lower": mean - t * se_pred,
            "upper": mean + t * se_pred,
        }
    )


def parse_fit(fit: Mapping[str, Any]) -> dict[str, Any]:
    """Decode a ``fits`` row (JSON columns) into terms, params, covariance and the interval inputs."""
    params = json.loads(fit["params_json"])
    cov = json.loads(fit["cov_json"])
    terms = list(params)
    if cov["terms"] != terms:
        raise ValueError(f"covariance terms {cov['terms']} do not match coefficients {terms}")
    return {
        "model": fit["model"],
        "terms": terms,
        "params": np.array([params[t] for t in terms], float),
        "cov": np.array(cov["matrix"], float),
        "sigma2": float(fit["sigma2"]),
        "df": float(fit["df"]),
        "rho": float(fit["within_trip_rho"]),
        "trip_var": _json_or(fit.get("trip_var_json"), None),
        "input_ranges": _json_or(fit.get("input_ranges_json"), {}),
    }


def _json_or(value: Any, default: Any) -> Any:
    """JSON column value, or ``default`` when NULL (None, NaN or pandas NA after a round trip)."""
    return json.loads(value) if isinstance(value, str | bytes) and value else default


def predict_from_fit(
    fit: Mapping[str, Any],
    trips: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    level: float = 0.99,
) -> pd.DataFrame:
    """Predict every trip in ``trips`` (and its segments, for micro models) with one published fit.

    Returns one row per trip with ``trip_id``, ``n_segments``, the :func:`predict_energy` columns,
    ``measured_kwh`` when ``trips`` has ``energy_kwh``, ``rel_error`` = (measured − predicted)/measured,
    and ``extrapolated`` (some input, a model term or a raw trip/segment input, outside the range the fit
    publishes in ``input_ranges_json``).
    """
    f = parse_fit(fit)
    design = trip_design(f["model"], trips, segments)
    x = design[f["terms"]].to_numpy(float)
    out = predict_energy(
        x,
        f["params"],
        f["cov"],
        f["sigma2"],
        f["df"],
        n_segments=design["n_segments"].to_numpy(float),
        rho=f["rho"],
        trip_var=f["trip_var"],
        level=level,
    )
    out.insert(0, "trip_id", design.index.to_numpy())
    out.insert(1, "n_segments", design["n_segments"].to_numpy())
    out["extrapolated"] = _extrapolated(f, trips, segments, design)
    if "energy_kwh" in trips.columns:
        measured = trips.set_index("trip_id")["energy_kwh"].reindex(out["trip_id"]).to_numpy(float)
        out["measured_kwh"] = measured
        with np.errstate(divide="ignore", invalid="ignore"):
            out["rel_error"] = (measured - out["predicted"].to_numpy()) / measured
    return out


def _extrapolated(f: dict[str, Any], trips, segments, design: pd.DataFrame) -> np.ndarray:
    """Per trip: any fitted unit (trip or segment) has an input outside the fit's observed range.

    Every published range counts: the model terms and the raw inputs (``trip.*``, ``segment.*``), since a
    trip at -25 °C with the climate off, or far shorter than any fitted one, is outside what the fit saw
    even when every term is inside. A key whose values the rows do not carry (a column absent or NULL)
    cannot be checked and flags nothing; a fit published before raw ranges existed has term keys only.
    """
    from pipelines.models.terms import is_micro, range_inputs, units

    ranges = f["input_ranges"]
    if not ranges:
        return np.zeros(len(design), bool)
    rows = units(f["model"], trips, segments) if is_micro(f["model"]) else trips
    values = range_inputs(f["model"], rows)
    outside = np.zeros(len(values), bool)
    for key, (lo, hi) in ranges.items():
        if key in values.columns:
            v = values[key].to_numpy(float)
            outside |= (v < lo) | (v > hi)  # NaN compares False: unknown is not outside
    flag = pd.Series(outside, index=rows["trip_id"].to_numpy()).groupby(level=0).any()
    return flag.reindex(design.index).fillna(False).to_numpy(bool)
