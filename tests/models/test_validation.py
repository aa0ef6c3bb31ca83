"""Leak-free validation: residual-blind shared test sets, screening inside folds, week blocks, LOTO."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipelines.models import fit_all
from pipelines.models.published import PublishedFit
from pipelines.models.screening import ScreeningRules, decisions_frame, screen_and_fit, trip_evidence
from pipelines.models.terms import units, with_year
from pipelines.models.validation import (
    SUBSETS,
    accuracy,
    blind_test_trips,
    covered,
    cross_validated,
    week_folds,
)

from .synthetic import make_synthetic


@pytest.fixture(scope="module")
def synth():
    return make_synthetic(500, seed=11)


@pytest.fixture(scope="module")
def outputs(synth):
    return fit_all(
        synth.trips,
        synth.segments,
        None,
        run_id="v",
        code_version="t",
        kfolds=5,
        vehicles=False,
        models=("macro", "hybrid", "micro_5min"),
    )


def test_screening_inside_folds_never_sees_the_test_trips(synth):
    """Wrecking the test fold's energies (no evidence to explain them) changes none of its predictions."""
    trips = with_year(synth.trips)
    evidence = trip_evidence(trips, ScreeningRules())
    none = decisions_frame(None)
    folds = week_folds(trips, 4)
    test = blind_test_trips(trips, evidence, none)
    kw = {"evidence": evidence, "decisions": none, "level": 0.99}
    for model in ("hybrid", "micro_5min"):
        base = cross_validated(model, trips, synth.segments, test, folds, **kw).set_index("trip_id")
        for f in range(4):
            wrecked = trips.copy()
            wrecked.loc[folds == f, "energy_kwh"] *= 5.0
            seg = synth.segments.copy()
            seg.loc[seg["trip_id"].isin(wrecked.loc[folds == f, "trip_id"]), "energy_kwh"] *= 5.0
            again = cross_validated(model, wrecked, seg, test, folds, **kw).set_index("trip_id")
            ids = base.index[base["fold"] == f]
            assert len(ids) > 20
            for col in ("predicted", "se_pred", "lower", "upper"):
                np.testing.assert_array_equal(again.loc[ids, col].to_numpy(), base.loc[ids, col].to_numpy())
            # ... while every other fold, which trained on the wrecked trips, moved.
            other = base.index[base["fold"] != f]
            assert not np.allclose(again.loc[other, "predicted"], base.loc[other, "predicted"])


def test_every_model_is_scored_on_the_same_residual_blind_test_set(outputs, synth):
    trips = with_year(synth.trips)
    severe = trip_evidence(trips, ScreeningRules())["severe"]
    assert severe.sum() >= 2  # the synthetic lapses of a minute or more
    p = outputs.predictions
    for method, expected in (
        ("year_ahead", trips.loc[trips["year"] == 2014, "trip_id"]),
        ("year_back", trips.loc[trips["year"] == 2013, "trip_id"]),
        ("kfold", trips["trip_id"]),
    ):
        expected = set(expected) - set(severe.index[severe])
        for model in ("macro", "hybrid", "micro_5min"):
            got = set(p.loc[(p["method"] == method) & (p["model"] == model), "trip_id"])
            assert got == expected, (method, model)
    # Trips the residual rule screened out of a fit (corrupt, with evidence) are still tested.
    scr = outputs.screening
    residual_excluded = set(scr.loc[(scr["decision"] == "exclude") & scr["candidate"], "trip_id"])
    assert residual_excluded and residual_excluded <= set(p.loc[p["method"] == "kfold", "trip_id"])
    acc = outputs.accuracy
    oos = acc[acc["method"] != "in_sample"]
    assert (oos.groupby(["method", "subset"])["n_test"].nunique() == 1).all()
    assert (oos["n"] == oos["n_test"]).all()
    assert set(acc["subset"]) == set(SUBSETS)
    allrows = acc[acc["subset"] == "all"].set_index(["model", "method"])
    bins = acc[acc["subset"].str.startswith("energy")].groupby(["model", "method"])["n"].sum()
    assert (bins == allrows["n"].reindex(bins.index)).all()  # the energy bins partition the trips


def test_year_ahead_and_year_back_use_the_other_years_fit(outputs):
    p = outputs.predictions
    fits = outputs.fits.set_index(["model", "year"])
    for method, fit_year in (("year_ahead", 2013), ("year_back", 2014)):
        rows = p[(p["method"] == method) & (p["model"] == "hybrid")]
        assert set(rows["year"]) == {fit_year}
        assert set(rows["fingerprint"]) == {fits.loc[("hybrid", fit_year), "fingerprint"]}


def test_week_folds_keep_each_week_together_and_use_every_fold(synth):
    folds = week_folds(synth.trips, 5)
    week = pd.to_datetime(synth.trips["date"]).dt.to_period("W-SUN")
    assert (pd.Series(folds).groupby(week.to_numpy()).nunique() == 1).all()
    assert set(folds) == set(range(5))


def test_small_fits_are_left_one_trip_out():
    s = make_synthetic(60, seed=3, years=(2013,))
    out = fit_all(s.trips, None, None, run_id="l", code_version="t", models=("hybrid",), vehicles=False)
    p = out.predictions[out.predictions["method"] == "loto"]
    assert set(out.predictions["method"]) == {"in_sample", "loto"}
    trips = with_year(s.trips)
    blind = blind_test_trips(trips, trip_evidence(trips, ScreeningRules()), decisions_frame(None))
    assert sorted(p["trip_id"]) == sorted(blind["trip_id"]) and p["fold"].is_unique
    # One trip's prediction is that of a fit screened and fitted on the other 59 alone.
    one = blind["trip_id"].iloc[7]
    rest = trips[trips["trip_id"] != one]
    fit, _, _ = screen_and_fit(
        "hybrid", units("hybrid", rest, None), trip_evidence(trips, ScreeningRules()), decisions_frame(None)
    )
    expected = PublishedFit.from_fit(fit, {"model": "hybrid"}).predict(trips[trips["trip_id"] == one])
    assert p.set_index("trip_id").loc[one, "predicted"] == pytest.approx(expected["predicted"].iloc[0])
    acc = out.accuracy.query("method == 'loto' and subset == 'all'")
    assert acc["n_test"].iloc[0] == len(blind)


def test_wape_weighs_trips_by_their_energy_and_mape_skips_near_zero_trips():
    p = pd.DataFrame(
        {
            "model": "m",
            "measured_kwh": [0.01, 1.0, 9.0],
            "predicted": [0.51, 1.5, 9.0],
            "df": 100.0,
            "se_pred": 1.0,
        }
    )
    p["rel_error"] = (p["measured_kwh"] - p["predicted"]) / p["measured_kwh"]
    a = accuracy(p, ["model"]).iloc[0]
    assert a["wape_pct"] == pytest.approx((0.5 + 0.5) / 10.01 * 100)
    assert a["mape_pct"] == pytest.approx((50.0 + 0.0) / 2)  # the 0.01 kWh trip says nothing relative
    assert a["rmse_kwh"] == pytest.approx(np.sqrt((0.25 + 0.25) / 3))


def test_coverage_uses_each_rows_own_df():
    # Rows of one group with different df (k-fold folds each have their own fit) and a missing one:
    # each is judged against its own t quantile, whatever the order of the rows.
    rng = np.random.default_rng(3)
    n = 400
    p = pd.DataFrame(
        {
            "model": "m",
            "measured_kwh": rng.normal(5.0, 1.0, n),
            "predicted": 5.0,
            "df": rng.choice([2.0, 5.0, 30.0, np.nan], n),
            "se_pred": 1.0,
        }
    )
    p["rel_error"] = (p["measured_kwh"] - p["predicted"]) / p["measured_kwh"]
    a = accuracy(p, ["model"]).iloc[0]
    for level in (0.5, 0.9, 0.99):
        t = np.array([stats.t.ppf(0.5 + level / 2.0, df) for df in p["df"]])
        inside = np.abs(p["measured_kwh"] - p["predicted"]).to_numpy() <= t * p["se_pred"].to_numpy()
        assert np.array_equal(covered(p, level), inside)
        assert inside.any() and not inside.all()
    assert a["coverage_90"] == np.mean(covered(p, 0.9))
