"""``fit_all``: every fit key, screened and fitted, with the tables the warehouse publishes."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipelines.models import parallel
from pipelines.models.fingerprint import MODELS_VERSION, content_fingerprint, keyed_fingerprint
from pipelines.models.published import PublishedFit, coefficient_rows
from pipelines.models.screening import (
    ScreeningRules,
    decisions_frame,
    load_decisions,
    rules_json,
    screen_and_fit,
    trip_evidence,
)
from pipelines.models.terms import (
    FIT_KEY,
    MODEL_TERMS,
    MODELS,
    fit_key_mask,
    model_segments,
    to_pandas,
    units,
    with_term_columns,
    with_year,
)
from pipelines.models.validation import (
    LOTO_MAX_TRIPS,
    SCORED_COLUMNS,
    accuracy_by_subset,
    blind_test_trips,
    cross_validated,
    predict_test,
    week_folds,
)

KEY = list(FIT_KEY)


@dataclass
class ModelOutputs:
    """The published tables. Every table has ``run_id``, ``code_version`` and its data window."""

    coefficients: pd.DataFrame
    fits: pd.DataFrame
    screening: pd.DataFrame
    predictions: pd.DataFrame
    accuracy: pd.DataFrame
    reused: list[tuple] = field(default_factory=list)  # fit keys taken unchanged from ``previous``
    # As ``previous`` of :func:`fit_all`: the predictions read only once the reused keys are known,
    # ``predictions_of(keys, cv_models)`` -> the in-sample rows of those (model, year, vehicle) keys and
    # the cross-validated rows of those models' all-years fleet fits (``predictions`` is then unused).
    predictions_of: Callable[[list[tuple], set[str]], pd.DataFrame] | None = None


def _decisions(decisions: Any) -> pd.DataFrame:
    if isinstance(decisions, str | Path):
        return load_decisions(decisions)
    return decisions_frame(decisions)


def _scopes(trips: pd.DataFrame, years, vehicles: bool, fleet: bool):
    """Fit keys' (year, vehicle) scopes: each year and all years (None), per vehicle and fleet (None)."""
    ys = sorted(int(y) for y in trips["year"].unique()) if years is None else sorted(int(y) for y in years)
    vs = sorted(trips["vehicle_id"].unique()) if vehicles else []
    scopes_v: list[str | None] = [*vs, *([None] if fleet else [])]
    return [(y, v) for y in [*ys, None] for v in scopes_v], ys


def _subset(trips: pd.DataFrame, year, vehicle, years: list[int]) -> pd.DataFrame:
    t = trips[trips["year"].isin(years)] if year is None else trips[trips["year"] == year]
    return t if vehicle is None else t[t["vehicle_id"] == vehicle]


def _window(t: pd.DataFrame) -> tuple[str | None, str | None]:
    if t.empty:
        return None, None
    d = pd.to_datetime(t["date"])
    return str(d.min().date()), str(d.max().date())


def fit_all(
    trips: Any,
    segments: Any,
    decisions: Any = None,
    *,
    years: list[int] | None = None,
    vehicles: bool = True,
    fleet: bool = True,
    run_id: str,
    code_version: str,
    models: tuple[str, ...] = MODELS,
    rules: ScreeningRules | None = None,
    previous: ModelOutputs | None = None,
    kfolds: int = 5,
    level: float = 0.99,
    workers: int = 1,
) -> ModelOutputs:
    """Screen and fit every (model, year, vehicle) key and build the published tables.

    Args:
        trips, segments: ``trips`` and ``segments`` tables (pandas or polars) as in docs/contracts.md;
            ``year`` is derived from ``date`` if absent.
        decisions: analyst decisions: a path to ``screening_decisions.toml``, a list of dicts, a
            DataFrame, or None.
        years: years to fit (default: all in the data); ``year`` None in the outputs = all those years.
        vehicles, fleet: fit per vehicle, and pooled over the fleet (``vehicle_id`` None).
        previous: outputs of an earlier run; keys whose fingerprint is unchanged are copied from it
            (its predictions through ``predictions_of`` when it has one: only the rows reused).
        kfolds: folds of the cross-validation (0 = none); level: coverage of published intervals.
        workers: processes for the independent fits (``pipelines.models.parallel``); the outputs are
            the same to the bit and in the same order whatever the number.

    Returns:
        :class:`ModelOutputs`. Predictions: ``method`` is ``in_sample`` (the key's own fit, for all its
        trips, ``excluded`` marking those screened out), ``year_ahead`` / ``year_back`` (fleet fit of
        year y predicting y+1 / y−1), ``kfold`` (all-years fleet, folds blocked by week) or ``loto``
        (leave one trip out, instead of k-fold below ``LOTO_MAX_TRIPS`` trips). Out-of-sample methods
        score one residual-blind test set per method, the same for every model, and screen each
        training set on its own (``pipelines.models.validation``). ``accuracy`` has one row per model,
        method and subset (all, energy bins, temperature bands).
    """
    rules = rules or ScreeningRules()
    trips_pd = with_term_columns(with_year(trips))
    # Read, never written: a copy would hold a second fleet's segments through the fits.
    seg_pd = to_pandas(segments, copy=False) if segments is not None else None
    dec = _decisions(decisions)
    evidence = trip_evidence(trips_pd, rules)
    rj = rules_json(rules)
    scopes, ys = _scopes(trips_pd, years, vehicles, fleet)
    prov = {"run_id": run_id, "code_version": code_version, "models_version": MODELS_VERSION}

    prev_fits = previous.fits.set_index(KEY) if previous is not None and len(previous.fits) else None
    blind = blind_test_trips(trips_pd[trips_pd["year"].isin(ys)], evidence, dec)
    screening = {"evidence": evidence, "decisions": dec, "rules": rules}
    # Every fit that is not reused, and every model's cross-validation, is an independent task: they
    # go to the pool a few ahead of the one awaited (cross-validations first, they are the longest),
    # each built as it is sent, and come back in order.
    # Scopes with the same trips (a one-vehicle fleet, a one-year history) are one fit: screened and
    # fitted once, published under each key (the fit never reads its key).
    subsets = [_subset(trips_pd, year, vehicle, ys) for year, vehicle in scopes]
    group_of = _same_trips(subsets)
    keyed: list[tuple[tuple, tuple[int, int] | None]] = []
    fits_to_run: list[tuple[int, list]] = []  # (scope group, its keys): a task each, built when sent
    reusable: set[str] = set()  # models whose all-years fleet fit is unchanged
    for model in models:
        per_group: dict[int, dict[str, Any]] = {}
        for (year, vehicle), g in zip(scopes, group_of, strict=True):
            t = subsets[g]
            if g not in per_group:
                # The rows are hashed and dropped: held for every scope and model at once, they were
                # most of the stage's memory (the worker derives them again from the task's trips).
                content = content_fingerprint(model, units(model, t, seg_pd), t, dec, rj)
                per_group[g] = {"content": content}
            group = per_group[g]
            ktuple = (model, year, vehicle)
            start, end = _window(t)
            fp = keyed_fingerprint(group["content"], year, vehicle)
            meta = {"fingerprint": fp, "data_start": start, "data_end": end, **prov}
            if prev_fits is not None and _same(prev_fits, ktuple, fp):
                keyed.append((ktuple, None))
                if year is None and vehicle is None:
                    reusable.add(model)
                continue
            if "task" not in group:
                group["task"], group["keys"] = len(fits_to_run), []
                fits_to_run.append((g, group["keys"]))
            keyed.append((ktuple, (group["task"], len(group["keys"]))))
            group["keys"].append((ktuple, meta))  # the task's list: filled before the pool runs it
    if previous is not None and previous.predictions_of is not None:
        reused_keys = [ktuple for ktuple, at in keyed if at is None]
        previous = replace(previous, predictions=previous.predictions_of(reused_keys, reusable))
    everything = trips_pd[trips_pd["year"].isin(ys)]
    cv_prev = _reusable_cv(previous, reusable, everything, kfolds, level)
    cv_models = [m for m in models if fleet and m not in cv_prev]
    cv = _cv_tasks(cv_models, everything, seg_pd, blind, kfolds, level, screening)
    tasks = _fit_tasks(fits_to_run, subsets, seg_pd, (evidence, dec, rules, level))
    done = parallel.run(itertools.chain((task for _, task in cv), tasks), workers, len(cv) + len(fits_to_run))
    cv_done = dict(zip((m for m, _ in cv), done[: len(cv)], strict=True))
    fitted = done[len(cv) :]

    fits, coefs, screens, preds = [], [], [], []
    published: dict[tuple, dict] = {}
    reused: list[tuple] = []
    for ktuple, at in keyed:
        if at is None:
            f_row, c_rows, s_rows, p_rows = _reuse(previous, ktuple, prov)
            reused.append(ktuple)
        else:
            f_row, c_rows, s_rows, p_rows = fitted[at[0]][at[1]]
        fits.append(f_row)
        coefs.append(c_rows)
        screens.append(s_rows)
        preds.append(p_rows)
        published[ktuple] = f_row

    oos, tests = _out_of_sample(
        models, ys, published, trips_pd, blind, seg_pd, kfolds, level, prov, cv_done, cv_prev
    )
    # The pieces go as soon as they are one frame: held beside it (by these lists and the pool's
    # results) they doubled the stage's peak, the fleet's in-sample predictions being most of it.
    preds += oos
    del done, fitted, cv_done, oos
    predictions = _concat(preds, release=True)
    acc = pd.DataFrame()
    if len(predictions):
        # One mask, one copy: the fleet's scored rows only (a copy of every scored row came first),
        # and only the columns scored (each subset copies its rows again).
        scored = ~predictions["excluded"].fillna(False).astype(bool)
        fleet_all = predictions["vehicle_id"].isna() & (
            (predictions["method"] != "in_sample") | predictions["year"].isna()
        )
        group = ["model", "method"]
        rows = predictions.loc[scored & fleet_all, [*group, *SCORED_COLUMNS]]
        acc = accuracy_by_subset(rows, trips_pd, tests, group)
        del rows
        start, end = _window(trips_pd[trips_pd["year"].isin(ys)])
        acc = acc.assign(data_start=start, data_end=end, **prov)
    coefficients = _concat(coefs)
    if len(coefficients):
        # Recorded so the GX suite can check complete term sets after the table went through storage.
        coefficients["n_terms"] = coefficients.groupby(KEY, dropna=False)["term"].transform("size")
        coefficients["n_terms_model"] = coefficients["model"].map(lambda m: len(MODEL_TERMS[m]))
    return ModelOutputs(
        coefficients=_typed(coefficients),
        fits=_typed(pd.DataFrame(fits)),
        screening=_typed(_concat(screens)),
        predictions=_typed(predictions),
        accuracy=acc,
        reused=reused,
    )


def _same_trips(subsets: list[pd.DataFrame]) -> list[int]:
    """Per scope, the first scope whose trips are the same rows of the same frame (itself if none)."""
    first: dict[bytes, int] = {}
    return [first.setdefault(t.index.to_numpy().tobytes(), i) for i, t in enumerate(subsets)]


def _fit_tasks(
    fits_to_run: list[tuple[int, list]], subsets: list[pd.DataFrame], seg_pd, shared: tuple
) -> Iterator[parallel.Task]:
    """The :func:`_fit_keys` task of each (scope group, keys), built as the pool takes it: a scope's
    segments are cut from the whole table only then, so the stage holds those of the tasks in flight,
    not of every scope of every model."""
    for g, keys in fits_to_run:
        t = subsets[g]
        # only the key's trips' segments of the model's duration travel (a fit or predict reads no others)
        seg_t = None if seg_pd is None else seg_pd[seg_pd["trip_id"].isin(t["trip_id"])]
        yield (_fit_keys, (keys, t, model_segments(keys[0][0][0], seg_t), *shared))


def _fit_keys(
    keys: list[tuple[tuple, dict]],
    t: pd.DataFrame,
    seg_t,
    evidence,
    dec,
    rules,
    level: float,
) -> list[tuple[dict, pd.DataFrame, pd.DataFrame, pd.DataFrame]]:
    """Screen and fit the model's rows of trips ``t`` (and their segments ``seg_t``) once, and publish
    the fit and its in-sample predictions under each of ``keys`` ((model, year, vehicle), provenance)
    whose rows these are (a task of :func:`parallel.run`)."""
    model = keys[0][0][0]
    fit, excluded, s_rows = screen_and_fit(model, units(model, t, seg_t), evidence, dec, rules)
    out = []
    predicted = None  # a prediction reads the fit's numbers, never its key: the same for every key
    for (_, year, vehicle), meta in keys:
        key = {"model": model, "year": year, "vehicle_id": vehicle}
        f_row = {**PublishedFit.from_fit(fit, key).to_row(), "n_excluded": len(excluded), **meta}
        c_rows = pd.DataFrame(coefficient_rows(fit, key)).assign(**meta)
        p_rows = pd.DataFrame()
        if fit.status != "not_estimable" and len(t):
            if predicted is None:
                # From the written row, as `ev-energy predict` will: the table is what it reproduces.
                predicted = PublishedFit.from_row(f_row).predict(t, seg_t, level=level)
            p_rows = predicted.assign(
                **key, method="in_sample", fold=None, level=level, df=f_row["df"], **meta
            )
            p_rows["excluded"] = p_rows["trip_id"].isin(excluded)
        out.append((f_row, c_rows, s_rows.assign(**key, **meta), p_rows))
    return out


def _cv_tasks(models, everything, seg_pd, blind, kfolds, level, screening) -> list[tuple[str, tuple]]:
    """Each model's k-fold (or leave-one-trip-out) cross-validation as a task, by model."""
    if not kfolds or len(everything) < 2 * kfolds:
        return []
    cv = "loto" if len(everything) < LOTO_MAX_TRIPS else "kfold"
    folds = np.arange(len(everything)) if cv == "loto" else week_folds(everything, kfolds)
    kwargs = {"level": level, **screening}
    return [
        (m, (cross_validated, (m, everything, model_segments(m, seg_pd), blind, folds), kwargs))
        for m in models
    ]


def _reusable_cv(
    previous: ModelOutputs | None, models: set[str], everything: pd.DataFrame, kfolds: int, level: float
) -> dict[str, pd.DataFrame]:
    """Cross-validated predictions of a previous run that hold as they are, by model.

    A model's cross-validation reads exactly what its all-years fleet fit's fingerprint covers (those
    trips and their segments, the screening evidence, decisions and rules; the folds are drawn from
    the trips), so when that fit is reused its folds' predictions are too, with their run id, as
    :func:`_reuse` keeps a reused fit's. Only for the same method and level (the stage always asks
    for the same folds).
    """
    if previous is None or not models or not kfolds or not len(previous.predictions):
        return {}
    method = "loto" if len(everything) < LOTO_MAX_TRIPS else "kfold"
    p = previous.predictions
    mine = p[(p["method"] == method) & p["year"].isna() & p["vehicle_id"].isna() & (p["level"] == level)]
    return {m: g for m, g in mine.groupby("model", sort=False) if m in models}


def _out_of_sample(
    models, ys, published, trips, blind, seg_pd, kfolds, level, prov, cv_done, cv_prev
) -> tuple[list[pd.DataFrame], dict[str, set]]:
    """Year-ahead, year-back and k-fold (or leave-one-trip-out) predictions of the fleet fits.

    Every model predicts the same residual-blind trips (``blind``) per method; returns the prediction
    frames and, per method, the trip ids of its test set (for ``accuracy.n_test``). ``cv_done``: each
    model's cross-validated predictions (:func:`_cv_tasks`, run); ``cv_prev``: those reused as they
    are (:func:`_reusable_cv`).
    """
    out: list[pd.DataFrame] = []
    tests: dict[str, set] = {}
    pairs = [(y0, y1, "year_ahead") for y0, y1 in itertools.pairwise(ys)]
    pairs += [(y1, y0, "year_back") for y0, y1 in itertools.pairwise(ys)]
    everything = trips[trips["year"].isin(ys)]
    cv = "loto" if len(everything) < LOTO_MAX_TRIPS else "kfold"
    for model in models:
        for train_year, test_year, method in pairs:
            train = published.get((model, train_year, None))
            test = blind[blind["year"] == test_year]
            if test.empty:
                continue
            tests.setdefault(method, set()).update(test["trip_id"])
            if train is None or train["status"] == "not_estimable":
                continue
            p = predict_test(PublishedFit.from_row(train), test, seg_pd, level)
            window = (train["data_start"], train["data_end"])
            labels = {"fold": None, "level": level, "df": p.pop("df")}
            out.append(
                _fleet_rows(p, model, train_year, method, train["fingerprint"], window, prov, **labels)
            )
        if model in cv_prev:
            tests.setdefault(cv, set()).update(blind["trip_id"])
            out.append(cv_prev[model])
        elif model in cv_done and (model, None, None) in published:
            p = cv_done[model]
            tests.setdefault(cv, set()).update(blind["trip_id"])
            if len(p):  # fold and df come with the rows: each fold has its own fit
                fingerprint = published[(model, None, None)]["fingerprint"]
                window = _window(everything)
                out.append(_fleet_rows(p, model, None, cv, fingerprint, window, prov, level=level))
    return out, tests


def _fleet_rows(
    p: pd.DataFrame, model: str, year, method: str, fingerprint: str, window: tuple, prov: dict, **labels
) -> pd.DataFrame:
    """Out-of-sample predictions of a fleet fit with the ``predictions`` key, method and provenance.

    ``labels`` (fold, level, df) go between the method and ``excluded``, in the order given.
    """
    key = {"model": model, "year": year, "vehicle_id": None, "method": method}
    source = {"excluded": False, "fingerprint": fingerprint, "data_start": window[0], "data_end": window[1]}
    return p.assign(**key, **labels, **source, **prov)


def _same(prev_fits: pd.DataFrame, ktuple: tuple, fp: str) -> bool:
    try:
        return bool(prev_fits.loc[[ktuple], "fingerprint"].iloc[0] == fp)
    except KeyError:
        return False


def _reuse(
    previous: ModelOutputs, ktuple: tuple, prov: dict
) -> tuple[dict, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Copy an unchanged fit's rows from a previous run (keeping their original run id and version)."""
    f = previous.fits[fit_key_mask(previous.fits, *ktuple)].iloc[0].to_dict()
    f = {k: (None if isinstance(v, float) and np.isnan(v) and k in ("year",) else v) for k, v in f.items()}
    f["year"], f["vehicle_id"] = ktuple[1], ktuple[2]
    c = previous.coefficients[fit_key_mask(previous.coefficients, *ktuple)]
    s = (
        previous.screening[fit_key_mask(previous.screening, *ktuple)]
        if len(previous.screening)
        else previous.screening
    )
    p = previous.predictions
    if len(p):
        p = p[fit_key_mask(p, *ktuple) & (p["method"] == "in_sample")]
    return f, c, s, p


def _concat(frames: list[pd.DataFrame], release: bool = False) -> pd.DataFrame:
    """The non-empty ``frames`` as one frame; ``release``: empty the caller's list too, so the pieces
    are freed once copied (when nothing else holds them)."""
    kept = [f for f in frames if f is not None and len(f)]
    if release:
        frames.clear()
    return pd.concat(kept, ignore_index=True) if kept else pd.DataFrame()


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    """Nullable integer year and string vehicle id, so NULL (all years, fleet) survives the warehouse."""
    if frame.empty:
        return frame
    if "year" in frame:
        frame["year"] = pd.array(frame["year"].astype("Float64").round(), dtype="Int64")
    if "vehicle_id" in frame:
        frame["vehicle_id"] = frame["vehicle_id"].astype("string")
    return frame
