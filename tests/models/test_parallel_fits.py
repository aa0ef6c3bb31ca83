"""``fit_all``'s independent fits in worker processes: the same tables to the bit, in the same order;
and a rerun whose all-years fits are unchanged reuses their cross-validation instead of redoing it.
No timing here: ``bench/bench_models.py`` measures the speed-up."""

from __future__ import annotations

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


def test_unchanged_all_years_fits_reuse_their_cross_validation(synth, fresh, monkeypatch) -> None:
    ran: list[str] = []
    cross_validated = api.cross_validated

    def counted(model, *args, **kwargs):
        ran.append(model)
        return cross_validated(model, *args, **kwargs)

    monkeypatch.setattr(api, "cross_validated", counted)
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
