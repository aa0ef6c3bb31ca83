"""``fit_all``'s independent fits in worker processes: the same tables to the bit, in the same order;
and a rerun whose all-years fits are unchanged reuses their cross-validation instead of redoing it.
No timing here: ``bench/bench_models.py`` measures the speed-up."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipelines.models import api, fit_all

from .synthetic import make_synthetic

TABLES = ("coefficients", "fits", "screening", "predictions", "accuracy")
KW = dict(run_id="r", code_version="t", models=("hybrid", "micro_5min"), kfolds=5)


@pytest.fixture(scope="module")
def synth():
    return make_synthetic(240, seed=11)


@pytest.fixture(scope="module")
def fresh(synth):
    return fit_all(synth.trips, synth.segments, None, workers=1, **KW)


def test_fits_in_two_processes_equal_one_process_to_the_bit(synth, fresh) -> None:
    two = fit_all(synth.trips, synth.segments, None, workers=2, **KW)
    assert len(fresh.fits) == 3 * 3 * 2  # (2013, 2014, all) x (two vehicles, fleet) x 2 models
    assert set(fresh.predictions["method"]) >= {"in_sample", "kfold", "year_ahead", "year_back"}
    for name in TABLES:
        pd.testing.assert_frame_equal(getattr(fresh, name), getattr(two, name), check_exact=True)


def _counted(monkeypatch, name: str) -> list[str]:
    """The models ``api.<name>`` is called for from now on (in this process)."""
    calls: list[str] = []
    original = getattr(api, name)

    def counted(model, *args, **kwargs):
        calls.append(model)
        return original(model, *args, **kwargs)

    monkeypatch.setattr(api, name, counted)
    return calls


def test_unchanged_all_years_fits_reuse_their_cross_validation(synth, fresh, monkeypatch) -> None:
    ran = _counted(monkeypatch, "cross_validated")
    again = fit_all(synth.trips, synth.segments, None, previous=fresh, **{**KW, "run_id": "r2"})
    assert ran == [] and len(again.reused) == len(fresh.fits)
    for name in ("predictions", "accuracy"):
        a, b = getattr(fresh, name), getattr(again, name)
        shown = [c for c in a.columns if c != "run_id"]
        pd.testing.assert_frame_equal(a[shown], b[shown], check_exact=True)
    # a day of 2014 more changes the all-years fits: their cross-validation runs again, every model
    t = synth.trips
    before = t[t["date"] != t.loc[t["year"] == 2014, "date"].max()]
    first = fit_all(before, synth.segments, None, kfolds=0, **{k: v for k, v in KW.items() if k != "kfolds"})
    ran.clear()
    second = fit_all(t, synth.segments, None, previous=first, **KW)
    assert sorted(ran) == sorted(KW["models"])
    cv = [p[p["method"] == "kfold"].reset_index(drop=True) for p in (second.predictions, fresh.predictions)]
    pd.testing.assert_frame_equal(cv[0], cv[1], check_exact=True)


def _without_run(outputs) -> dict[str, pd.DataFrame]:
    # What ``bench/compare_runs.py --rtol 0`` compares: every column but the run that wrote the row.
    return {n: getattr(outputs, n).drop(columns="run_id", errors="ignore") for n in TABLES}


def _assert_same_tables(a, b) -> None:
    for name, frame in _without_run(a).items():
        pd.testing.assert_frame_equal(frame, _without_run(b)[name], check_exact=True, obj=name)


def test_a_day_more_with_reuse_equals_a_refit_from_scratch(synth, fresh) -> None:
    """History, then one more day with the history's outputs as ``previous``: the tables equal a
    from-scratch fit of the same trips to the bit; only the new day's year and all years are refitted."""
    t = synth.trips
    day = t["date"] == t.loc[t["year"] == 2014, "date"].max()
    history = fit_all(t[~day], synth.segments, None, workers=1, **{**KW, "run_id": "h"})
    daily = fit_all(t, synth.segments, None, previous=history, workers=1, **{**KW, "run_id": "d"})
    _assert_same_tables(daily, fresh)
    touched = {(y, v) for y in (2014, None) for v in (None, *t.loc[day, "vehicle_id"])}
    keys = {(m, y, v) for m in KW["models"] for y in (2013, 2014, None) for v in ("leaf01", "leaf02", None)}
    assert set(daily.reused) == {k for k in keys if k[1:] not in touched}


def test_an_earlier_years_trip_or_a_decision_refits_exactly_the_fits_that_read_it(synth, fresh) -> None:
    """A changed 2013 trip of leaf01 refits leaf01's and the fleet's 2013 and all-years fits (and the
    cross-validation), nothing of 2014 or of leaf02's 2013; a decision about a trip the same. Both
    equal a from-scratch fit."""
    t = synth.trips.copy()
    trip = t[(t["year"] == 2013) & (t["vehicle_id"] == "leaf01")].index[0]
    t.loc[trip, "energy_kwh"] += 0.5
    changed = fit_all(t, synth.segments, None, previous=fresh, workers=1, **{**KW, "run_id": "c"})
    touched = {(2013, "leaf01"), (2013, None), (None, "leaf01"), (None, None)}
    keys = {(m, y, v) for m in KW["models"] for y in (2013, 2014, None) for v in ("leaf01", "leaf02", None)}
    assert keys - set(changed.reused) == {(m, y, v) for m in KW["models"] for y, v in touched}
    _assert_same_tables(changed, fit_all(t, synth.segments, None, workers=1, **{**KW, "run_id": "c"}))

    trip_id = synth.trips.loc[trip, "trip_id"]
    dec = [{"trip_id": trip_id, "action": "exclude", "reason": "test", "analyst": "x", "date": "2026-01-01"}]
    decided = fit_all(synth.trips, synth.segments, dec, previous=fresh, workers=1, **{**KW, "run_id": "e"})
    assert set(decided.reused) == set(changed.reused)
    _assert_same_tables(
        decided, fit_all(synth.trips, synth.segments, dec, workers=1, **{**KW, "run_id": "e"})
    )


def test_scopes_with_the_same_trips_are_fitted_once(monkeypatch) -> None:
    """One vehicle in one year: its fit, the fleet's, and both all-years fits read the same rows, so
    one screening runs and its fit is published under all four keys, identical but for the key."""
    one = make_synthetic(120, seed=5, vehicles=("leaf01",), years=(2013,))
    calls = _counted(monkeypatch, "screen_and_fit")
    out = fit_all(one.trips, one.segments, None, models=("hybrid",), kfolds=0, run_id="r", code_version="t")
    assert calls == ["hybrid"] and len(out.fits) == 4
    key = ["model", "year", "vehicle_id", "fingerprint"]
    fits = out.fits.drop(columns=key)
    assert (fits == fits.iloc[0]).where(fits.notna(), True).all().all()


def test_tasks_are_taken_as_they_are_sent_not_all_at_once() -> None:
    """``parallel.run`` takes a generator's tasks only as it sends them: while the first task runs, no
    more than the window ahead has been built (``fit_all`` cuts each scope's segments at that moment,
    so the stage holds the inputs of the tasks in flight, not of every fit at once)."""
    import threading

    from pipelines.models import parallel

    built: list[int] = []
    first_may_finish = threading.Event()

    def task(i: int) -> int:
        if i == 0:
            first_may_finish.wait(10)
        return len(built)

    def tasks():
        for i in range(40):
            built.append(i)
            if len(built) == parallel.AHEAD_PER_WORKER * 2:
                first_may_finish.set()  # the window is full: only now may the head's result come
            yield (task, (i,))

    results = parallel.run(tasks(), workers=2, count=40, kind="thread")
    assert results[0] <= parallel.AHEAD_PER_WORKER * 2  # the head ran with only the window built
    assert len(built) == 40 and len(results) == 40


def test_a_models_segments_are_all_its_units_read(synth) -> None:
    """What a fit's worker is sent (``model_segments``: the model's duration, the columns models read)
    gives the model's units as the whole table does, and the same fit and predictions to the bit: no
    column left out is read. For every model, also when no segment has the model's duration."""
    from pipelines.models.published import PublishedFit
    from pipelines.models.screening import ScreeningRules, decisions_frame, screen_and_fit, trip_evidence
    from pipelines.models.terms import MODELS, model_segments, units, with_term_columns, with_year

    trips = with_term_columns(with_year(synth.trips))
    segments = synth.segments
    evidence, decisions = trip_evidence(trips, ScreeningRules()), decisions_frame(None)
    no_ten = segments[segments["segment_minutes"] != 10]
    for model in MODELS:
        for seg in (segments, no_ten):
            sent = model_segments(model, seg)
            assert sent is None or len(sent) <= len(seg)
            narrow, whole = units(model, trips, sent), units(model, trips, seg)
            pd.testing.assert_frame_equal(narrow, whole[narrow.columns], check_exact=True)
            fits = [screen_and_fit(model, u, evidence, decisions)[0] for u in (narrow, whole)]
            if fits[0].status == "not_estimable":
                assert fits[1].status == "not_estimable"
                continue
            assert np.array_equal(fits[0].params, fits[1].params)
            predicted = [PublishedFit.from_fit(f, {"model": model}).predict(trips, s) for f, s in
                         zip(fits, (sent, seg), strict=True)]  # fmt: skip
            pd.testing.assert_frame_equal(predicted[0], predicted[1], check_exact=True)
    assert model_segments("macro", segments) is None
    micro = model_segments("micro_5min", segments)
    assert set(micro["segment_minutes"]) == {5}
    assert {"start_ts", "end_ts", "n_samples", "cmf"}.isdisjoint(micro.columns)


def _blas_threads() -> list[int]:
    from threadpoolctl import threadpool_info

    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


@pytest.mark.parametrize("workers", [1, 2])
def test_every_fit_runs_with_blas_on_one_thread(workers: int) -> None:
    """Here and in the workers, whatever the process had set: the floats must not follow the cores."""
    import numpy  # noqa: F401 - its OpenBLAS must be loaded for threadpoolctl to see it
    from threadpoolctl import threadpool_limits

    from pipelines.models import parallel

    with threadpool_limits(limits=2, user_api="blas"):
        seen = parallel.run([(_blas_threads, ()) for _ in range(3)], workers)
        assert _blas_threads() and set(_blas_threads()) == {2}  # restored after the tasks
    assert all(threads and set(threads) == {1} for threads in seen), seen
