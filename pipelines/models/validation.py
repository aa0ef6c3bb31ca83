"""Out-of-sample accuracy, which the paper did not do: leak-free, and the same test trips for every model.

A *test set* is residual-blind: the trips of the test scope minus only the exclusions no residual
decides (the ``severe`` evidence rule and analysts' ``exclude`` decisions, see
:func:`blind_test_trips`). It is the same for every model, so their scores compare, and no model's
screening has looked at it. Every training set is screened on its own (``screen_and_fit``), so a fold
never sees its test trips, through its coefficients or through its screening.

Methods: ``year_ahead`` (the fleet fit of year y predicts year y+1), ``year_back`` (y+1 predicts y),
``kfold`` (folds blocked by calendar week, so a trip and its same-week return leg are tested together)
and, when the fit has fewer than :data:`LOTO_MAX_TRIPS` trips, ``loto`` (leave one trip out) instead of
k-fold: five folds of 40 trips score a handful of trips per fold and swing with one fragment.

Predictions come from :meth:`pipelines.models.published.PublishedFit.predict`, exactly as the published
ones, and are scored with :func:`accuracy` per :func:`subsets` (overall, per bin of trip energy, per
band of ambient temperature).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

# Re-exported: the folds live in pipelines.models.folds (the fit's calibration uses them too).
from pipelines.models.folds import fold_of, week_folds  # noqa: F401
from pipelines.models.published import PublishedFit, finite_or_none
from pipelines.models.screening import ScreeningRules, screen_and_fit
from pipelines.models.terms import units

LEVELS = (0.90, 0.95, 0.99)
# Below this many trips a fit is cross-validated trip by trip (leave-one-trip-out) instead of k-fold.
LOTO_MAX_TRIPS = 100
# Trips below this measured energy are left out of the relative metrics (MAPE, bias): a relative error
# of a near-zero measurement says nothing. WAPE and RMSE count every trip.
MIN_RELATIVE_KWH = 0.05
# Subsets of the accuracy table: (label, trips column, lower edge inclusive, upper edge exclusive).
ENERGY_BINS: tuple[tuple[str, float, float], ...] = (
    ("energy < 1 kWh", -np.inf, 1.0),
    ("energy 1-2.5 kWh", 1.0, 2.5),
    ("energy 2.5-5 kWh", 2.5, 5.0),
    ("energy > 5 kWh", 5.0, np.inf),
)
TEMPERATURE_BANDS: tuple[tuple[str, float, float], ...] = (
    ("T < 5 °C", -np.inf, 5.0),
    ("T 5-15 °C", 5.0, 15.0),
    ("T 15-25 °C", 15.0, 25.0),
    ("T ≥ 25 °C", 25.0, np.inf),
)
SUBSETS: tuple[str, ...] = ("all", *(b[0] for b in ENERGY_BINS), *(b[0] for b in TEMPERATURE_BANDS))
# The predictions columns the scores read (beside the trip and its group): what accuracy needs of them.
SCORED_COLUMNS: tuple[str, ...] = ("trip_id", "measured_kwh", "predicted", "rel_error", "se_pred", "df")


def blind_test_trips(trips: pd.DataFrame, evidence: pd.DataFrame, decisions: pd.DataFrame) -> pd.DataFrame:
    """The trips a test set may hold: all but those excluded without looking at any residual.

    ``evidence`` is :func:`pipelines.models.screening.trip_evidence` (its ``severe`` column), decisions
    the analysts' (their ``exclude`` actions; a ``keep`` overrides the severe rule, as in screening).
    """
    severe = set(evidence.index[evidence["severe"].astype(bool)]) if "severe" in evidence else set()
    if len(decisions):
        severe -= set(decisions.loc[decisions["action"] == "keep", "trip_id"])
        severe |= set(decisions.loc[decisions["action"] == "exclude", "trip_id"])
    return trips[~trips["trip_id"].isin(severe)]


def predict_test(fit: PublishedFit, test: pd.DataFrame, segments, level: float) -> pd.DataFrame:
    """A fit's predictions of test trips, with the fit's ``df`` on every row (as a ``fits`` row holds it)."""
    pred = fit.predict(test, segments, level=level)
    pred["df"] = finite_or_none(fit.df)
    return pred


def cross_validated(
    model: str,
    trips: pd.DataFrame,
    segments: pd.DataFrame | None,
    test: pd.DataFrame,
    folds: np.ndarray,
    *,
    evidence: pd.DataFrame,
    decisions: pd.DataFrame,
    rules: ScreeningRules | None = None,
    level: float = 0.99,
) -> pd.DataFrame:
    """Predict each fold's test trips from a fit screened and fitted on the other folds only.

    Args:
        trips: every trip of the scope (the training candidates); folds: one fold label per row of it.
        test: the residual-blind trips to score (:func:`blind_test_trips`), a subset of ``trips``.
        evidence, decisions, rules: as :func:`pipelines.models.screening.screen_and_fit` takes them.

    Returns:
        One row per scored test trip (:meth:`PublishedFit.predict` columns) with ``fold`` and ``df``.
    """
    fold = pd.Series(folds, index=trips["trip_id"].to_numpy())
    out = []
    for f in pd.unique(folds):
        test_f = test[test["trip_id"].map(fold).eq(f).to_numpy(bool)]
        if test_f.empty:
            continue
        train = trips[folds != f]
        fit, _, _ = screen_and_fit(model, units(model, train, segments), evidence, decisions, rules)
        if fit.status == "not_estimable":
            continue
        pred = predict_test(PublishedFit.from_fit(fit, {"model": model}, vifs=False), test_f, segments, level)
        pred["fold"] = int(f)
        out.append(pred)
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()


def covered(pred: pd.DataFrame, level: float) -> np.ndarray:
    """Whether each measured value lies in its ``level`` prediction interval (from se_pred and df)."""
    return _inside(pred, (level,))[0]


def _inside(pred: pd.DataFrame, levels: tuple[float, ...]) -> list[np.ndarray]:
    """:func:`covered` at each of ``levels``, the columns read once for all."""
    miss = np.abs(pred["measured_kwh"] - pred["predicted"]).to_numpy()
    half = pred["se_pred"].to_numpy()
    # One quantile per distinct df (a group has one or a few), not per row: the same numbers, as
    # the quantile is computed element by element.
    df, rows = np.unique(pred["df"].to_numpy(float), return_inverse=True)
    rows = rows.reshape(-1)
    return [miss <= stats.t.ppf(0.5 + level / 2.0, df)[rows] * half for level in levels]


def subsets(trips: pd.DataFrame) -> Iterator[tuple[str, pd.Series]]:
    """Each accuracy subset's label and its trip ids: all trips, per energy bin, per temperature band.

    Bins use the trip's measured ``energy_kwh``; bands its ``mean_ambient_c`` (trips without a
    temperature fall in no band).
    """
    yield "all", trips["trip_id"]
    for column, bins in (("energy_kwh", ENERGY_BINS), ("mean_ambient_c", TEMPERATURE_BANDS)):
        if column not in trips:
            continue
        v = pd.to_numeric(trips[column], errors="coerce")
        for label, lo, hi in bins:
            yield label, trips.loc[((v >= lo) & (v < hi)).fillna(False).to_numpy(bool), "trip_id"]


def scores(g: pd.DataFrame) -> dict[str, Any]:
    """MAPE, WAPE, RMSE, bias and coverage of one group of predictions (see :func:`accuracy`)."""
    rel = g.loc[g["measured_kwh"].abs() >= MIN_RELATIVE_KWH, "rel_error"]
    err = g["measured_kwh"] - g["predicted"]
    total = float(g["measured_kwh"].abs().sum())
    row: dict[str, Any] = {
        "n": len(g),
        "mape_pct": float(rel.abs().mean() * 100),
        "wape_pct": float(err.abs().sum() / total * 100) if total > 0 else float("nan"),
        "median_ape_pct": float(rel.abs().median() * 100),
        "bias_pct": float(rel.mean() * 100),
        "mae_kwh": float(err.abs().mean()),
        "rmse_kwh": float(np.sqrt((err**2).mean())),
    }
    inside = _inside(g, LEVELS) if len(g) else [None] * len(LEVELS)
    for level, within in zip(LEVELS, inside, strict=True):
        row[f"coverage_{round(level * 100)}"] = float(within.mean()) if within is not None else float("nan")
    return row


def accuracy(pred: pd.DataFrame, group: list[str]) -> pd.DataFrame:
    """MAPE, WAPE, bias, errors and interval coverage per group of a predictions frame.

    ``mape_pct`` = mean |rel_error|·100 and ``bias_pct`` = mean rel_error·100 (positive: under-predicted)
    over trips with |measured| ≥ :data:`MIN_RELATIVE_KWH`; ``wape_pct`` = Σ|error| / Σ|measured|·100 over
    all, which weighs trips by their energy; ``coverage_XX`` = share of trips inside their XX % interval.
    """
    rows: list[dict[str, Any]] = []
    for key, g in pred.groupby(group, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        rows.append({**dict(zip(group, key, strict=True)), **scores(g)})
    return pd.DataFrame(rows)


def accuracy_by_subset(
    pred: pd.DataFrame, trips: pd.DataFrame, tests: dict[str, set], group: list[str]
) -> pd.DataFrame:
    """:func:`accuracy` per group and per :func:`subsets` of the trips, with ``subset`` and ``n_test``.

    ``tests`` maps each ``method`` to the trip ids of its test set (shared by every model), so
    ``n_test`` is the size of the method's test set in the subset: a model that scored fewer trips
    (``n`` < ``n_test``) could not predict some of them. Methods not in ``tests`` (in-sample, each
    model's own screened trips) get ``n_test`` = ``n``.
    """
    parts = []
    # Looked up as Python strings once: masking an Arrow string column converts it on every call.
    trip_ids = pd.Series(pred["trip_id"].to_numpy(object), index=pred.index)
    for label, ids in subsets(trips):
        ids = set(ids)
        a = accuracy(pred[trip_ids.isin(ids)], group)
        if a.empty:
            continue
        n_test = a["method"].map(lambda m, ids=ids: len(tests[m] & ids) if m in tests else np.nan)
        parts.append(a.assign(subset=label, n_test=n_test.fillna(a["n"]).astype("int64")))
    if not parts:
        return pd.DataFrame()
    out = pd.concat(parts, ignore_index=True)
    order = {s: i for i, s in enumerate(SUBSETS)}
    out = out.sort_values([*group, "subset"], key=lambda c: c.map(order) if c.name == "subset" else c)
    lead = [*group, "subset", "n_test"]
    return out[[*lead, *(c for c in out.columns if c not in lead)]].reset_index(drop=True)
