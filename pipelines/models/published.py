"""The published fit: one ``fits`` row as a typed object that serialises itself and predicts.

The model stage turns a :class:`~pipelines.models.fit.FitResult` into a :class:`PublishedFit`
(:meth:`PublishedFit.from_fit`) and writes it as a ``fits`` row (:meth:`PublishedFit.to_row`);
``ev-energy predict``, the out-of-sample checks and the ``predictions`` table read one back
(:meth:`PublishedFit.from_row`) and call :meth:`PublishedFit.predict`, which, like statsmodels'
``PredictionResults.summary_frame``, gives the prediction and its interval bounds per trip. A prediction
uses nothing but what the row holds, so ``ev-energy predict`` on a stored row reproduces the
``predictions`` table exactly. :func:`coefficient_rows` builds the ``coefficients`` table of a fit.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from pipelines.models.fit import FitResult
from pipelines.models.predict import predict_energy
from pipelines.models.terms import (
    FIT_KEY,
    MODEL_TERMS,
    design_matrix,
    range_inputs,
    trip_design,
    units,
    variance_inputs,
)

__all__ = ["PublishedFit", "coefficient_rows", "finite_or_none", "predict_from_fit"]

# The ``fits`` columns a PublishedFit owns, in the order it writes them; any other column of a row
# (provenance: n_excluded, fingerprint, data window, run and versions; ``source``) rides in ``extra``.
_COLUMNS = (
    *FIT_KEY,
    "status", "why", "n", "n_trips", "adj_r2", "r2", "sigma2", "df", "df_resid", "within_trip_rho",
    "trip_var_json", "var_model_json", "cov_type", "params_json", "cov_json", "cov_classical_json", "se_json", "se_hc3_json",
    "se_cluster_json", "vif_json", "input_ranges_json", "dropped_terms",
)  # fmt: skip


def finite_or_none(v: float | None) -> float | None:
    """A published number: a finite float, else None (NULL rather than NaN or inf in the tables)."""
    return None if v is None or not np.isfinite(v) else float(v)


def _missing(v: Any) -> bool:
    # NULL after a trip through pandas or Parquet: None, NaN or pd.NA.
    return v is None or (not isinstance(v, str | bytes | list | dict) and bool(pd.isna(v)))


def _float(v: Any) -> float:
    return float("nan") if _missing(v) else float(v)


def _json(v: Any, default: Any) -> Any:
    """A JSON column's value, or ``default`` when NULL."""
    return json.loads(v) if isinstance(v, str | bytes) and v else default


def _terms_json(terms: tuple[str, ...], values: np.ndarray | None) -> dict[str, float] | None:
    return None if values is None else dict(zip(terms, map(float, values[: len(terms)]), strict=True))


@dataclass(frozen=True, eq=False)
class PublishedFit:
    """One fit as the ``fits`` table publishes it: what a prediction needs, and the diagnostics beside it.

    ``params``, ``cov`` and ``cov_classical`` are aligned with ``terms`` (estimated terms only; all empty
    for a ``not_estimable`` fit). Numbers a fit does not have are NaN here and NULL in the row.
    """

    model: str
    year: int | None
    vehicle_id: str | None
    status: str
    why: str | None
    n: int | None
    n_trips: int | None
    adj_r2: float
    r2: float
    sigma2: float  # residual variance of one fitted unit (trip, or segment for micro)
    df: float  # degrees of freedom of the interval's t quantile
    df_resid: float
    within_trip_rho: float
    trip_var: dict[str, float] | None  # micro: Var(trip sum) = tau2 + per_segment·k + pair·k(k−1)
    var_model: dict[str, float] | None  # Var(trip error) = Σ coefficient·input (terms.VARIANCE_INPUTS)
    cov_type: str | None
    terms: tuple[str, ...]
    params: np.ndarray
    cov: np.ndarray  # the covariance predictions propagate (trip-clustered for micro)
    cov_classical: np.ndarray
    se: dict[str, float]
    se_hc3: dict[str, float]
    se_cluster: dict[str, float] | None
    vif: dict[str, float]
    input_ranges: dict[str, list[float]]  # term or ``trip.``/``segment.`` input → [min, max] fitted
    dropped_terms: tuple[str, ...]
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_fit(cls, fit: FitResult, key: Mapping[str, Any], *, vifs: bool = True) -> PublishedFit:
        """The published form of ``fit`` under ``key`` (``model``, and ``year``/``vehicle_id``, None = all).

        ``vifs=False``: without the VIFs (an OLS per term), for a fit that only predicts (a
        cross-validation fold's).
        """
        estimable = fit.status != "not_estimable"
        terms = tuple(fit.terms) if estimable else ()
        n = len(terms)  # an unestimated fit publishes empty parameter sets, not NaN-filled ones
        empty = np.empty((0, 0))
        return cls(
            model=key.get("model", fit.model),
            year=key.get("year"),
            vehicle_id=key.get("vehicle_id"),
            status=fit.status,
            why=fit.why,
            n=fit.nobs,
            n_trips=fit.n_trips,
            adj_r2=float(fit.adj_r2),
            r2=float(fit.r2),
            sigma2=float(fit.sigma2),
            df=float(fit.df_pred),
            df_resid=float(fit.df_resid),
            within_trip_rho=float(fit.within_trip_rho),
            trip_var=fit.trip_var,
            var_model=fit.var_model if estimable else None,
            cov_type=fit.cov_pred_type,
            terms=terms,
            params=np.asarray(fit.params[:n], float),
            cov=np.asarray(fit.cov_pred, float) if estimable else empty,
            cov_classical=np.asarray(fit.cov, float) if estimable else empty,
            se=_terms_json(terms, fit.se) or {},
            se_hc3=_terms_json(terms, fit.se_hc3) or {},
            se_cluster=_terms_json(terms, fit.se_cluster),
            vif=fit.vif if vifs else {},
            input_ranges=fit.input_ranges,
            dropped_terms=tuple(fit.dropped_terms),
        )

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> PublishedFit:
        """Decode a ``fits`` row (a dict, or a pandas row of the table or of ``fits.parquet``)."""
        params = json.loads(row["params_json"])
        terms = tuple(params)
        cov = json.loads(row["cov_json"])
        if tuple(cov["terms"]) != terms:
            raise ValueError(f"covariance terms {cov['terms']} do not match coefficients {list(terms)}")
        classical = _json(row.get("cov_classical_json"), {"matrix": []})
        p = len(terms)
        year, vehicle, n, n_trips = (row.get(k) for k in ("year", "vehicle_id", "n", "n_trips"))
        return cls(
            model=str(row["model"]),
            year=None if _missing(year) else int(year),
            vehicle_id=None if _missing(vehicle) else str(vehicle),
            status=str(row["status"]),
            why=None if _missing(row.get("why")) else str(row["why"]),
            n=None if _missing(n) else int(n),
            n_trips=None if _missing(n_trips) else int(n_trips),
            adj_r2=_float(row.get("adj_r2")),
            r2=_float(row.get("r2")),
            sigma2=_float(row["sigma2"]),
            df=_float(row["df"]),
            df_resid=_float(row.get("df_resid")),
            within_trip_rho=_float(row.get("within_trip_rho")),
            trip_var=_json(row.get("trip_var_json"), None),
            var_model=_json(row.get("var_model_json"), None),
            cov_type=None if _missing(row.get("cov_type")) else str(row["cov_type"]),
            terms=terms,
            params=np.array([params[t] for t in terms], float),
            cov=np.array(cov["matrix"], float).reshape(p, p),
            cov_classical=np.array(classical["matrix"], float).reshape(p, p) if p else np.empty((0, 0)),
            se=_json(row.get("se_json"), {}),
            se_hc3=_json(row.get("se_hc3_json"), {}),
            se_cluster=_json(row.get("se_cluster_json"), None),
            vif=_json(row.get("vif_json"), {}),
            input_ranges=_json(row.get("input_ranges_json"), {}),
            dropped_terms=tuple(t for t in str(row.get("dropped_terms") or "").split(",") if t),
            extra={k: v for k, v in row.items() if k not in _COLUMNS},
        )

    @classmethod
    def of(cls, fit: PublishedFit | Mapping[str, Any]) -> PublishedFit:
        """``fit`` itself, or the decoded row when given a ``fits`` row."""
        return fit if isinstance(fit, PublishedFit) else cls.from_row(fit)

    def to_row(self) -> dict[str, Any]:
        """The ``fits`` row (``sql/schema/model_tables.sql``): JSON columns, NULL for missing numbers."""
        return {
            "model": self.model,
            "year": self.year,
            "vehicle_id": self.vehicle_id,
            "status": self.status,
            "why": self.why,
            "n": self.n,
            "n_trips": self.n_trips,
            "adj_r2": finite_or_none(self.adj_r2),
            "r2": finite_or_none(self.r2),
            "sigma2": finite_or_none(self.sigma2),
            "df": finite_or_none(self.df),
            "df_resid": finite_or_none(self.df_resid),
            "within_trip_rho": finite_or_none(self.within_trip_rho),
            "trip_var_json": None if self.trip_var is None else json.dumps(self.trip_var),
            "var_model_json": None if self.var_model is None else json.dumps(self.var_model),
            "cov_type": self.cov_type,
            "params_json": json.dumps(_terms_json(self.terms, self.params)),
            "cov_json": json.dumps({"terms": list(self.terms), "matrix": self.cov.tolist()}),
            "cov_classical_json": json.dumps(
                {"terms": list(self.terms), "matrix": self.cov_classical.tolist()}
            ),
            "se_json": json.dumps(self.se),
            "se_hc3_json": json.dumps(self.se_hc3),
            "se_cluster_json": None if self.se_cluster is None else json.dumps(self.se_cluster),
            "vif_json": json.dumps(self.vif),
            "input_ranges_json": json.dumps(self.input_ranges),
            "dropped_terms": ",".join(self.dropped_terms),
            **self.extra,
        }

    def design(self, rows: pd.DataFrame) -> np.ndarray:
        """Design rows of the estimated terms (in ``terms`` order) for the model's units ``rows``."""
        return design_matrix(self.model, rows)[list(self.terms)].to_numpy(float)

    def predict(
        self, trips: pd.DataFrame, segments: pd.DataFrame | None = None, *, level: float = 0.99
    ) -> pd.DataFrame:
        """Predict every trip in ``trips`` (and its segments, for micro models) with this fit.

        Returns one row per trip with ``trip_id``, ``n_segments``, the :func:`predict_energy` columns
        (``predicted``, ``se_mean``, ``se_pred``, and the ``level`` interval ``lower``/``upper``),
        ``extrapolated`` (some input, a model term or a raw trip/segment input, outside the range the fit
        publishes), and ``measured_kwh`` and ``rel_error`` = (measured − predicted)/measured when ``trips``
        has ``energy_kwh``. A micro trip is the sum of its segments, with the within-trip error model.
        """
        # The design, the variance model and the range check all read the model's units: built once.
        rows = units(self.model, trips, segments)
        design = trip_design(self.model, trips, segments, rows=rows)
        out = predict_energy(
            design[list(self.terms)].to_numpy(float),
            self.params,
            self.cov,
            self.sigma2,
            self.df,
            n_segments=design["n_segments"].to_numpy(float),
            rho=self.within_trip_rho,
            trip_var=self.trip_var,
            var_resid=self._unit_variance(rows, design.index),
            level=level,
        )
        out.insert(0, "trip_id", design.index.to_numpy())
        out.insert(1, "n_segments", design["n_segments"].to_numpy())
        out["extrapolated"] = self._extrapolated(rows, design)
        if "energy_kwh" in trips.columns:
            measured = trips.set_index("trip_id")["energy_kwh"].reindex(out["trip_id"]).to_numpy(float)
            out["measured_kwh"] = measured
            with np.errstate(divide="ignore", invalid="ignore"):
                out["rel_error"] = (measured - out["predicted"].to_numpy()) / measured
        return out

    def residual_variance(self, trips: pd.DataFrame, segments, trip_ids: pd.Index) -> np.ndarray | None:
        """Per trip (in ``trip_ids`` order) the variance model's error variance, NaN where an input is
        missing; None for a fit without a variance model."""
        return self._unit_variance(units(self.model, trips, segments), trip_ids)

    def _unit_variance(self, rows: pd.DataFrame, trip_ids: pd.Index) -> np.ndarray | None:
        """:meth:`residual_variance` from the model's units of those trips (:func:`units`)."""
        if not self.var_model:
            return None
        # The inputs the fit's variance model was fitted on, in its order (a paper model's: VARIANCE_INPUTS).
        names = tuple(self.var_model)
        x = variance_inputs(rows, names).reindex(trip_ids)
        coef = np.array([self.var_model[name] for name in names], float)
        return x.to_numpy(float) @ coef

    def predict_units(self, rows: pd.DataFrame, *, level: float = 0.99) -> pd.DataFrame:
        """Each fitted unit of ``rows`` (a trip; a segment for micro models) predicted on its own.

        The residual variance is the fit's σ² of one unit (no sum over a trip); columns as
        :func:`predict_energy`.
        """
        return predict_energy(self.design(rows), self.params, self.cov, self.sigma2, self.df, level=level)

    def _extrapolated(self, rows: pd.DataFrame, design: pd.DataFrame) -> np.ndarray:
        """Per trip: any fitted unit (trip or segment) has an input outside the fit's observed range.

        Every published range counts: the model terms and the raw inputs (``trip.*``, ``segment.*``),
        since a trip at -25 °C with the climate off, or far shorter than any fitted one, is outside what
        the fit saw even when every term is inside. A key whose values the rows do not carry (a column
        absent or NULL) cannot be checked and flags nothing; a fit published before raw ranges existed
        has term keys only.
        """
        if not self.input_ranges:
            return np.zeros(len(design), bool)
        values = range_inputs(self.model, rows)
        outside = np.zeros(len(values), bool)
        for key, (lo, hi) in self.input_ranges.items():
            if key in values.columns:
                v = values[key].to_numpy(float)
                outside |= (v < lo) | (v > hi)  # NaN compares False: unknown is not outside
        flag = pd.Series(outside, index=rows["trip_id"].to_numpy()).groupby(level=0).any()
        return flag.reindex(design.index).fillna(False).to_numpy(bool)


def predict_from_fit(
    fit: PublishedFit | Mapping[str, Any],
    trips: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    level: float = 0.99,
) -> pd.DataFrame:
    """:meth:`PublishedFit.predict` of a published fit or of a ``fits`` row (kept for row-holding callers)."""
    return PublishedFit.of(fit).predict(trips, segments, level=level)


def coefficient_rows(fit: FitResult, key: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per term of the model, in the paper's order, also for terms that could not be estimated."""
    index = {t: i for i, t in enumerate(fit.terms)} if fit.status != "not_estimable" else {}
    rows = []
    for term in MODEL_TERMS[fit.model]:
        i = index.get(term)
        estimated = i is not None

        def at(arr, i=i, estimated=estimated):
            return finite_or_none(arr[i]) if estimated and arr is not None else None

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
                "p_value_cluster": at(fit.pvalues_cluster),
                "contribution_pct": at(fit.contribution_pct),
                "vif": finite_or_none(fit.vif.get(term, np.nan)) if estimated else None,
                "adj_r2": finite_or_none(fit.adj_r2),
                "n": fit.nobs,
                "n_trips": fit.n_trips,
                "status": fit.status,
                "why": fit.why,
            }
        )
    return rows
