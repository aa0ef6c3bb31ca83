"""OLS fit of one model on one set of rows, with the diagnostics the paper reports and a few it does not.

Classical standard errors are the paper's (Tables 1-2); HC3 (heteroskedasticity-robust) errors sit beside
them because trip energy errors grow with trip size. Micro models are fitted on segments whose errors are
correlated within a trip, so they also get trip-clustered errors, and the within-trip residual correlation
is estimated for the prediction intervals of whole trips (see ``predict.py``).

Trip errors grow with the trip: a constant residual variance makes intervals too wide for short trips
and too narrow for long ones. Every fit therefore also publishes a variance model of a whole trip's
error, Var = a + b·distance + c·duration + d·aux (:func:`trip_error_variance`), fitted on its own
training residuals only, which the prediction intervals use. It changes no coefficient.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pandas as pd
from scipy.optimize import nnls

from pipelines.models.folds import fold_of, week_folds
from pipelines.models.terms import (
    EXTENDED_OPTIONAL,
    MODEL_TERMS,
    VARIANCE_INPUTS,
    design_matrix,
    is_micro,
    range_inputs,
    variance_inputs,
    variance_names,
)

# "say fewer than five per parameter": below this many trips per estimated coefficient a fit is not sound.
MIN_TRIPS_PER_PARAMETER = 5


@dataclass
class FitResult:
    """Everything one OLS fit publishes. Arrays are aligned with ``terms`` (estimated terms only)."""

    model: str
    terms: list[str]
    dropped_terms: list[str]
    params: np.ndarray
    cov: np.ndarray  # classical (nonrobust) covariance of the coefficients
    cov_pred: np.ndarray  # covariance used for prediction: classical, or trip-clustered for micro models
    cov_pred_type: str
    se: np.ndarray
    se_hc3: np.ndarray
    se_cluster: np.ndarray | None
    pvalues: np.ndarray
    pvalues_cluster: np.ndarray | None  # from the trip-clustered SE, t with n_trips − 1 df (micro)
    beta: np.ndarray
    contribution_pct: np.ndarray
    input_ranges: dict[str, list[float]]
    sigma2: float
    df_resid: float
    df_pred: float
    within_trip_rho: float
    # Micro models: Var(trip sum of residuals) = tau2 + per_segment·k + pair·k(k−1); None for trip models.
    trip_var: dict[str, float] | None
    # Var(trip error) = Σ coefficient·input over :data:`VARIANCE_INPUTS` ("constant" = 1); None: σ² only.
    var_model: dict[str, float] | None
    nobs: int
    n_trips: int
    r2: float
    adj_r2: float
    status: str
    why: str
    # Per-row diagnostics, indexed like the rows that were fitted.
    resid: pd.Series = field(repr=False)
    fitted: pd.Series = field(repr=False)
    std_resid: pd.Series = field(repr=False)
    cooks: pd.Series = field(repr=False)
    # The fitted design, for the VIFs on first use: most fits are never published (screening's
    # intermediate refits, every cross-validation fold), and their VIFs, an OLS per term, were a
    # quarter of the two-year default's model fits.
    design: pd.DataFrame | None = field(default=None, repr=False)

    @cached_property
    def vif(self) -> dict[str, float]:
        """Variance inflation factor of every estimated non-constant term (empty when nothing was)."""
        return {} if self.design is None else _vifs(self.design)


def _trip_sums(resid: np.ndarray, trip_ids: np.ndarray) -> tuple[pd.Series, pd.Series, pd.Series]:
    """Per trip, in first-seen order: sum of its segment residuals, their sum of squares, and k."""
    frame = pd.DataFrame({"e": resid, "t": trip_ids})
    g = frame.groupby("t", sort=False)["e"]
    return g.sum(), (frame["e"] ** 2).groupby(frame["t"], sort=False).sum(), g.size()


def _within_trip_correlation(resid: np.ndarray, trip_ids: np.ndarray, sigma2: float) -> float:
    """Exchangeable within-trip correlation of segment residuals (moment estimator).

    ρ = Σ_trips Σ_{i≠j} e_i e_j / (σ² Σ_trips k(k−1)). Negative estimates are set to 0: a trip interval
    narrower than the independent-errors one is not something the data here can justify.
    """
    sums, sumsq, k = _trip_sums(resid, trip_ids)
    pairs = float((k * (k - 1)).sum())
    if pairs <= 0 or sigma2 <= 0:
        return 0.0
    rho = float(((sums**2 - sumsq).sum()) / (sigma2 * pairs))
    return float(np.clip(rho, 0.0, 0.999))


def _trip_variance(resid: np.ndarray, trip_ids: np.ndarray) -> dict[str, float]:
    """Variance of a trip's summed segment residuals as a function of its number of segments k.

    Var(Σe) = τ² + s·k + c·k(k−1): τ² is error that belongs to the trip whatever its length (warm-up,
    integration error), s the independent per-segment part, c the covariance of two segments of the same
    trip (exchangeable). Fitted by non-negative least squares of the squared trip sums on (1, k, k(k−1)).
    The exchangeable model alone (τ² = 0) makes short trips' intervals too narrow when part of the error
    is per trip; the independent model (τ² = c = 0) makes all of them too narrow.
    """
    sums, _, k = _trip_sums(resid, trip_ids)
    sums, k = sums.to_numpy(), k.to_numpy(float)
    a = np.column_stack([np.ones_like(k), k, k * (k - 1.0)])
    coef, _ = nnls(a, sums**2)
    return {"tau2": float(coef[0]), "per_segment": float(coef[1]), "pair": float(coef[2])}


def trip_error_variance(
    resid: np.ndarray,
    leverage: np.ndarray | None,
    trip_ids: np.ndarray,
    rows: pd.DataFrame,
    names: tuple[str, ...] = VARIANCE_INPUTS,
) -> dict[str, float] | None:
    """Variance of a whole trip's error as a non-negative linear function of the trip's size.

    Var(e) = a + b·distance_km + c·duration_h + d·aux (:data:`VARIANCE_INPUTS`): per-km and per-hour
    error (integration, traffic, wind), and climate use, whose warm-up transients are the largest
    single error of a cold trip. Fitted by non-negative least squares of the squared trip residuals
    on those inputs. Trip models scale each squared residual by 1/(1 − leverage), which makes it
    unbiased for the trip's error variance (a fitted row's residual is smaller than a new trip's
    error); a micro trip's residual is the sum of its segments'. None when nothing can be fitted.
    """
    e = pd.Series(resid, index=trip_ids)
    if leverage is not None:
        e = e / np.sqrt(np.clip(1.0 - leverage, 1e-6, None))
    sums = e.groupby(level=0, sort=False).sum()
    x = variance_inputs(rows.assign(trip_id=trip_ids), names).reindex(sums.index)
    ok = x.notna().all(axis=1).to_numpy()
    if ok.sum() <= len(names):
        return None
    coef, _ = nnls(x.to_numpy(float)[ok], sums.to_numpy(float)[ok] ** 2)
    if not np.any(coef > 0):
        return None
    return dict(zip(names, map(float, coef), strict=True))


# Models whose optional terms are kept only where they lower the leave-one-trip-out error of the very
# rows fitted (:func:`unhelpful_terms`): the extended model's additions to the hybrid. Run inside every
# fit, so inside every training fold of the validation too (the selection never sees a test trip).
SELECTED_MODELS: tuple[str, ...] = ("extended",)


def loo_abs_error(x: np.ndarray, y: np.ndarray) -> float:
    """Σ |leave-one-out residual| of OLS, exactly (PRESS residuals e_i / (1 − h_ii)), one fit.

    Absolute, like WAPE: a handful of long trips must not decide alone what a term is worth.
    """
    q, r = np.linalg.qr(x)
    if np.min(np.abs(np.diag(r))) < 1e-10 * np.max(np.abs(np.diag(r))):
        return float("inf")
    resid = y - q @ (q.T @ y)
    h = np.einsum("ij,ij->i", q, q)
    return float(np.sum(np.abs(resid / np.clip(1.0 - h, 1e-9, None))))


def unhelpful_terms(x: pd.DataFrame, y: pd.Series, optional: tuple[str, ...]) -> list[str]:
    """The ``optional`` columns of ``x`` that forward selection by leave-one-out error leaves out.

    From the columns that are not optional, repeatedly adds the optional term that lowers
    :func:`loo_abs_error` the most, while one does; returns the ones never added. Forward, not
    backward: with few trips a full design's leave-one-out errors are themselves noisy, and a term
    must earn its place from the smaller model (backward elimination from all twelve parameters kept
    the wrong ones on the 20 TUM i3 trips: leave-one-trip-out WAPE 15.4 % against the hybrid's 12.8 %).
    """
    yv = y.to_numpy(float)
    chosen = [c for c in x.columns if c not in optional]
    left = [c for c in x.columns if c in optional]
    best = loo_abs_error(x[chosen].to_numpy(float), yv)
    while left:
        trial = {
            t: loo_abs_error(x[[c for c in x.columns if c in chosen or c == t]].to_numpy(float), yv)
            for t in left
        }
        term, score = min(trial.items(), key=lambda kv: (kv[1], kv[0]))
        if score >= best:
            break
        chosen.append(term)
        left.remove(term)
        best = score
    return left


# Models whose variance model is calibrated by cross-fitting (:func:`calibrated_variance`). The paper's
# five keep theirs as published (their numbers must not move).
CALIBRATED_MODELS: tuple[str, ...] = ("extended",)
CALIBRATION_FOLDS = 5
CALIBRATION_LEVEL = 0.99


def calibrated_variance(
    x: pd.DataFrame, y: pd.Series, rows: pd.DataFrame, var_model: dict[str, float], df: float
) -> tuple[dict[str, float], float]:
    """Scale a trip model's variance model so that cross-fitted errors fit its intervals.

    Normalised cross-conformal: the fitted rows are split into :data:`CALIBRATION_FOLDS` folds blocked
    by week (``folds.week_folds``; by trip where ``rows`` has no date); each fold is predicted by OLS on
    the others, and its errors are divided by their predicted standard deviation (variance model plus
    the fold fit's variance of the mean). The scale is the square of the :data:`CALIBRATION_LEVEL`
    quantile of those |z| over the t quantile the interval uses, never below 1. Why: the leverage-scaled
    residuals make the variance model unbiased for the mean square, but the extended model's errors
    are heavier-tailed than normal (a capped regeneration, a cold start go one way), so a 99 % interval
    from the mean square alone covered 0.958-0.967 of a year ahead's 2.5-5 kWh trips on the default data.
    Returns the scaled coefficients and the scale.
    """
    from scipy import stats  # why: see fit_ols (definitions load without the statistics stack)

    names = tuple(var_model)
    trip_ids = rows["trip_id"].to_numpy() if "trip_id" in rows else np.arange(len(rows))
    folds = week_folds(rows, CALIBRATION_FOLDS) if "date" in rows else fold_of(trip_ids, CALIBRATION_FOLDS)
    xv = x.to_numpy(float)
    yv = y.to_numpy(float)
    var = variance_inputs(rows.assign(trip_id=trip_ids), names).to_numpy(float) @ np.array(
        [var_model[n] for n in names], float
    )
    z = np.full(len(yv), np.nan)
    for f in np.unique(folds):
        test, train = folds == f, folds != f
        if train.sum() <= xv.shape[1] or np.linalg.matrix_rank(xv[train]) < xv.shape[1]:
            continue
        beta, *_ = np.linalg.lstsq(xv[train], yv[train], rcond=None)
        resid = yv[train] - xv[train] @ beta
        s2 = float(resid @ resid) / (train.sum() - xv.shape[1])
        inv = np.linalg.pinv(xv[train].T @ xv[train])
        mean_var = s2 * np.einsum("ij,jk,ik->i", xv[test], inv, xv[test])
        z[test] = (yv[test] - xv[test] @ beta) / np.sqrt(var[test] + mean_var)
    z = np.abs(z[np.isfinite(z)])
    if len(z) < 10 * CALIBRATION_FOLDS:
        return var_model, 1.0
    t = stats.t.ppf(0.5 + CALIBRATION_LEVEL / 2.0, df)
    scale = max(1.0, float(np.quantile(z, CALIBRATION_LEVEL) / t) ** 2)
    return {n: c * scale for n, c in var_model.items()}, scale


def _vifs(x: pd.DataFrame) -> dict[str, float]:
    """Variance inflation factor of every non-constant term (computed with the intercept in the design)."""
    from statsmodels.stats.outliers_influence import variance_inflation_factor  # why: see fit_ols

    values = x.to_numpy(float)
    out: dict[str, float] = {}
    for i, term in enumerate(x.columns):
        if term == "constant":
            continue
        with np.errstate(divide="ignore", invalid="ignore"):
            out[term] = float(variance_inflation_factor(values, i))
    return out


def input_ranges(model: str, rows: pd.DataFrame, terms: list[str]) -> dict[str, list[float]]:
    """``[min, max]`` of every published input over the fitted ``rows``: the estimated ``terms`` (by
    term name, per fitted unit) and the raw inputs (``trip.<input>``, and ``segment.<input>`` for micro
    models; see :func:`pipelines.models.terms.range_inputs`). A raw input with no finite value (a
    source without climate data) is left out rather than published as NaN.
    """
    values = range_inputs(model, rows)
    out: dict[str, list[float]] = {}
    for key in values.columns:
        if "." not in key and key not in terms:
            continue  # a dropped term has no coefficient, so its range says nothing about the fit
        v = values[key].to_numpy(float)
        v = v[np.isfinite(v)]
        if len(v):
            out[key] = [float(v.min()), float(v.max())]
    return out


def empty_fit(model: str, rows: pd.DataFrame, status: str, why: str) -> FitResult:
    """A FitResult that carries only why nothing could be estimated."""
    terms = list(MODEL_TERMS[model])
    nan = np.full(len(terms), np.nan)
    empty = pd.Series(dtype=float)
    n_trips = int(rows["trip_id"].nunique()) if "trip_id" in rows else len(rows)
    return FitResult(
        model=model,
        terms=terms,
        dropped_terms=[],
        params=nan,
        cov=np.full((len(terms), len(terms)), np.nan),
        cov_pred=np.full((len(terms), len(terms)), np.nan),
        cov_pred_type="none",
        se=nan,
        se_hc3=nan,
        se_cluster=None,
        pvalues=nan,
        pvalues_cluster=None,
        beta=nan,
        contribution_pct=nan,
        input_ranges={},
        sigma2=float("nan"),
        df_resid=float("nan"),
        df_pred=float("nan"),
        within_trip_rho=float("nan"),
        trip_var=None,
        var_model=None,
        nobs=len(rows),
        n_trips=n_trips,
        r2=float("nan"),
        adj_r2=float("nan"),
        status=status,
        why=why,
        resid=empty,
        fitted=empty,
        std_resid=empty,
        cooks=empty,
    )


def fit_ols(model: str, rows: pd.DataFrame) -> FitResult:
    """Fit ``energy_kwh ~ terms`` by OLS with an intercept on ``rows`` (trips, or one duration's segments).

    Rows with a missing regressor or energy are left out of the fit (they are counted in ``why``). A term
    that does not vary in the data (e.g. ``aux`` on a source without climate data) cannot be estimated: it
    is dropped and listed in ``dropped_terms`` rather than making the whole fit singular.

    ``status`` is ``ok``; ``too_few_trips`` (fewer than five trips per parameter: estimated but not sound);
    ``not_estimable`` (no more rows than parameters, or a singular design: nothing estimated).
    """
    # Imported here, not at the top: statsmodels takes seconds to import, and every process that loads
    # the Dagster definitions (the UI's code server, each step of a multiprocess run, a sensor tick)
    # imports this module without fitting anything.
    from statsmodels.regression.linear_model import OLS

    x_all = design_matrix(model, rows)
    y_all = pd.to_numeric(rows["energy_kwh"], errors="coerce").astype(float)
    ok = x_all.notna().all(axis=1) & y_all.notna() & np.isfinite(y_all)
    n_missing = int((~ok).sum())
    x, y = x_all[ok], y_all[ok]
    trip_ids = rows.loc[ok, "trip_id"].to_numpy() if "trip_id" in rows else np.arange(len(x))
    n_trips = len(pd.unique(trip_ids))
    notes = [f"{n_missing} rows with missing values left out"] if n_missing else []

    dropped = [t for t in x.columns if t != "constant" and len(x) and np.ptp(x[t].to_numpy()) == 0]
    x = x.drop(columns=dropped)
    if dropped:
        notes.append("not identifiable (constant in the data): " + ", ".join(dropped))
    if model in SELECTED_MODELS:
        # An optional term non-zero in fewer trips than one parameter needs (MIN_TRIPS_PER_PARAMETER)
        # is estimated from those few trips alone: not offered to the selection, whose leave-one-out
        # error cannot judge it either (on the 20 TUM i3 trips, 4 below 5 °C: offering heating_cold
        # raised the leave-one-trip-out WAPE from 11.92 to 13.44 %).
        sparse = [
            t
            for t in EXTENDED_OPTIONAL
            if t in x.columns and int((x[t].to_numpy() != 0).sum()) < MIN_TRIPS_PER_PARAMETER
        ]
        if sparse:
            x = x.drop(columns=sparse)
            dropped = [*dropped, *sparse]
            notes.append(
                f"non-zero in fewer than {MIN_TRIPS_PER_PARAMETER} trips, not offered: " + ", ".join(sparse)
            )
    if model in SELECTED_MODELS and len(x) > x.shape[1] + 1:
        unhelpful = unhelpful_terms(x, y, EXTENDED_OPTIONAL)
        if unhelpful:
            x = x.drop(columns=unhelpful)
            dropped = [*dropped, *unhelpful]
            notes.append("no leave-one-out gain in this data, not kept: " + ", ".join(unhelpful))
    terms = list(x.columns)
    p = len(terms)
    if len(x) <= p:
        return empty_fit(
            model, rows, "not_estimable", "; ".join([f"{len(x)} rows for {p} parameters", *notes])
        )
    if np.linalg.matrix_rank(x.to_numpy(float)) < p:
        return empty_fit(model, rows, "not_estimable", "; ".join(["singular design", *notes]))

    res = OLS(y.to_numpy(float), x.to_numpy(float)).fit()
    hc3 = res.get_robustcov_results(cov_type="HC3")
    micro = is_micro(model)
    se_cluster = p_cluster = None
    cov_pred, cov_pred_type, df_pred = res.cov_params(), "nonrobust", float(res.df_resid)
    rho = 0.0
    if micro:
        codes = pd.factorize(trip_ids)[0]
        if n_trips > p:
            cl = res.get_robustcov_results(cov_type="cluster", groups=codes)
            se_cluster = np.asarray(cl.bse)
            p_cluster = np.asarray(cl.pvalues)
            cov_pred, cov_pred_type = np.asarray(cl.cov_params()), "cluster_trip"
            df_pred = float(n_trips - 1)
        rho = _within_trip_correlation(np.asarray(res.resid), trip_ids, float(res.mse_resid))
        trip_var = _trip_variance(np.asarray(res.resid), trip_ids)
    else:
        trip_var = None

    infl = res.get_influence()
    leverage = None if micro else np.asarray(infl.hat_matrix_diag)
    var_model = trip_error_variance(
        np.asarray(res.resid), leverage, trip_ids, rows.loc[ok], variance_names(model)
    )
    if var_model is not None and model in CALIBRATED_MODELS and not micro:
        var_model, _ = calibrated_variance(x, y, rows.loc[ok], var_model, float(res.df_resid))
    sd_y = float(np.std(y, ddof=1))
    sd_x = x.std(ddof=1).to_numpy()
    beta = np.where(np.array(terms) == "constant", np.nan, res.params * sd_x / sd_y)
    total = float(y.sum())
    contribution = res.params * x.sum().to_numpy() / total * 100.0

    status, why = "ok", ""
    if n_trips < MIN_TRIPS_PER_PARAMETER * p:
        status = "too_few_trips"
        why = f"{n_trips} trips for {p} parameters (need {MIN_TRIPS_PER_PARAMETER * p})"
    why = "; ".join([w for w in [why, *notes] if w])

    index = x.index
    return FitResult(
        model=model,
        terms=terms,
        dropped_terms=dropped,
        params=np.asarray(res.params),
        cov=np.asarray(res.cov_params()),
        cov_pred=np.asarray(cov_pred),
        cov_pred_type=cov_pred_type,
        se=np.asarray(res.bse),
        se_hc3=np.asarray(hc3.bse),
        se_cluster=se_cluster,
        pvalues=np.asarray(res.pvalues),
        pvalues_cluster=p_cluster,
        beta=beta,
        contribution_pct=np.asarray(contribution),
        input_ranges=input_ranges(model, rows.loc[ok], terms),
        sigma2=float(res.mse_resid),
        df_resid=float(res.df_resid),
        df_pred=df_pred,
        within_trip_rho=rho,
        trip_var=trip_var,
        var_model=var_model,
        nobs=len(x),
        n_trips=n_trips,
        r2=float(res.rsquared),
        adj_r2=float(res.rsquared_adj),
        status=status,
        why=why,
        resid=pd.Series(np.asarray(res.resid), index=index),
        fitted=pd.Series(np.asarray(res.fittedvalues), index=index),
        std_resid=pd.Series(np.asarray(infl.resid_studentized_internal), index=index),
        cooks=pd.Series(np.asarray(infl.cooks_distance[0]), index=index),
        design=x,
    )
