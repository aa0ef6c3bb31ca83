"""Turn a FitResult into the rows of the published tables (``fits``, ``coefficients``)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from pipelines.models.fit import FitResult
from pipelines.models.terms import MODEL_TERMS


def _num(v: float) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


def fit_row(fit: FitResult, key: dict[str, Any]) -> dict[str, Any]:
    """One ``fits`` row: everything prediction needs, as JSON, plus diagnostics and the fit's status."""
    estimable = fit.status != "not_estimable"
    terms = fit.terms if estimable else []
    n = len(terms)  # an unestimated fit publishes empty parameter sets, not NaN-filled ones
    return {
        **key,
        "status": fit.status,
        "why": fit.why,
        "n": fit.nobs,
        "n_trips": fit.n_trips,
        "adj_r2": _num(fit.adj_r2),
        "r2": _num(fit.r2),
        "sigma2": _num(fit.sigma2),
        "df": _num(fit.df_pred),
        "df_resid": _num(fit.df_resid),
        "within_trip_rho": _num(fit.within_trip_rho),
        "trip_var_json": None if fit.trip_var is None else json.dumps(fit.trip_var),
        "cov_type": fit.cov_pred_type,
        "params_json": json.dumps({t: float(b) for t, b in zip(terms, fit.params[:n], strict=True)}),
        "cov_json": json.dumps(
            {"terms": terms, "matrix": np.asarray(fit.cov_pred).tolist() if estimable else []}
        ),
        "cov_classical_json": json.dumps(
            {"terms": terms, "matrix": np.asarray(fit.cov).tolist() if estimable else []}
        ),
        "se_json": json.dumps(dict(zip(terms, map(float, fit.se[:n]), strict=True))),
        "se_hc3_json": json.dumps(dict(zip(terms, map(float, fit.se_hc3[:n]), strict=True))),
        "se_cluster_json": None
        if fit.se_cluster is None
        else json.dumps(dict(zip(terms, map(float, fit.se_cluster[:n]), strict=True))),
        "vif_json": json.dumps(fit.vif),
        "input_ranges_json": json.dumps(fit.input_ranges),
        "dropped_terms": ",".join(fit.dropped_terms),
    }


def coefficient_rows(fit: FitResult, key: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per term of the model, in the paper's order, also for terms that could not be estimated."""
    index = {t: i for i, t in enumerate(fit.terms)} if fit.status != "not_estimable" else {}
    rows = []
    for term in MODEL_TERMS[fit.model]:
        i = index.get(term)
        estimated = i is not None

        def at(arr, i=i, estimated=estimated):
            return _num(arr[i]) if estimated and arr is not None else None

        rows.append(
            {
                **key,
                "term": term,
                "term_status": "estimated"
                if estimated
                else ("dropped" if term in fit.dropped_terms else "none"),
                "b": at(fit.params),
                "se": at(fit.se),
                "se_hc3": at(fit.se_hc3),
                "se_cluster": at(fit.se_cluster),
                "beta": at(fit.beta),
                "p_value": at(fit.pvalues),
                "contribution_pct": at(fit.contribution_pct),
                "vif": _num(fit.vif.get(term, np.nan)) if estimated else None,
                "adj_r2": _num(fit.adj_r2),
                "n": fit.nobs,
                "n_trips": fit.n_trips,
                "status": fit.status,
                "why": fit.why,
            }
        )
    return rows
