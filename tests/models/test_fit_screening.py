"""Fits, screening and predictions against synthetic data with known coefficients and known corruption."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipelines.models import MODEL_TERMS, fit_all
from pipelines.models.published import PublishedFit
from pipelines.models.terms import PAPER_MODELS, key_mask

from .synthetic import make_synthetic


@pytest.fixture(scope="module")
def synth():
    return make_synthetic(800, seed=1)


@pytest.fixture(scope="module")
def outputs(synth):
    return fit_all(synth.trips, synth.segments, None, run_id="test-run", code_version="test", kfolds=5)


def _fleet_all(frame: pd.DataFrame, model: str) -> pd.DataFrame:
    return frame[
        key_mask(frame, "model", model) & key_mask(frame, "year", None) & key_mask(frame, "vehicle_id", None)
    ]


def test_every_model_fits_for_each_year_and_all_years(outputs):
    f = outputs.fits[outputs.fits["vehicle_id"].isna()]
    for model in MODEL_TERMS:
        for year in (2013, 2014, None):
            row = f[key_mask(f, "model", model) & key_mask(f, "year", year)]
            assert len(row) == 1, (model, year)
            if model not in PAPER_MODELS:
                # These trips carry only the paper's inputs (a warehouse older than the extended
                # model's columns): the extended fit says so instead of failing the run.
                assert row["status"].iloc[0] == "not_estimable", row[["status", "why"]]
                assert "rows with missing values left out" in row["why"].iloc[0]
                continue
            assert row["status"].iloc[0] == "ok", row[["status", "why"]]
            assert 0 <= row["adj_r2"].iloc[0] <= 1


def test_hybrid_recovers_known_coefficients(outputs, synth):
    c = _fleet_all(outputs.coefficients, "hybrid").set_index("term")
    for term, true in synth.truth.items():
        b, se = c.loc[term, "b"], c.loc[term, "se"]
        # Within 4 SE of the truth: a wrong column, unit or sign would be tens of SE away.
        assert abs(b - true) < 4 * se, (term, b, se, true)


def test_hybrid_beats_macro(outputs):
    f = outputs.fits.set_index(["model"])[outputs.fits["vehicle_id"].isna().to_numpy()]
    for year in (2013, 2014, None):
        sel = key_mask(outputs.fits, "year", year) & outputs.fits["vehicle_id"].isna()
        r2 = outputs.fits[sel].set_index("model")["adj_r2"]
        assert r2["hybrid"] > r2["macro"], (year, r2)
    assert len(f)


def test_screening_precision_and_recall(outputs, synth):
    s = _fleet_all(outputs.screening, "hybrid")
    excluded = set(s.loc[s["decision"] == "exclude", "trip_id"])
    label = synth.trips.set_index("trip_id")["label"]
    corrupt = set(label.index[label == "corrupt"])
    clean = set(label.index[label != "corrupt"])
    assert len(excluded & corrupt) >= 0.9 * len(corrupt)
    assert len(excluded & clean) <= 0.02 * len(clean)
    # Genuine outliers (large error, clean data) are flagged but kept: flagged is not excluded.
    genuine = set(label.index[label == "genuine"])
    flagged = set(s["trip_id"])
    assert len(genuine & flagged) >= 0.5 * len(genuine)
    assert not genuine & excluded


def test_screening_records_evidence_and_reason(outputs):
    s = outputs.screening
    ex = s[s["decision"] == "exclude"]
    assert len(ex)
    assert (ex["evidence"].str.len() > 0).all()
    assert ex["reason"].str.startswith("unreliable data").all()
    kept = s[s["decision"] == "keep"]
    assert (kept["evidence"] == "").all()
    assert {"std_resid", "cooks_d", "iteration", "evidence_json", "fingerprint", "run_id"} <= set(s.columns)


def test_analyst_decisions_override_the_rule(synth):
    t = synth.trips
    y13 = t[t["year"] == 2013]
    base = fit_all(y13, synth.segments, None, run_id="a", code_version="t", models=("hybrid",), kfolds=0)
    s = _year_fleet(base.screening, 2013)
    drop_me = s.loc[s["decision"] == "exclude", "trip_id"].iloc[0]
    keep_me = s.loc[s["decision"] == "keep", "trip_id"].iloc[0]
    never_flagged = sorted(set(y13["trip_id"]) - set(s["trip_id"]))[0]
    decisions = [
        {
            "trip_id": drop_me,
            "action": "keep",
            "reason": "checked: tunnel lapse",
            "analyst": "x",
            "date": "2026-01-01",
        },
        {
            "trip_id": keep_me,
            "action": "exclude",
            "reason": "driver log: towing",
            "analyst": "x",
            "date": "2026-01-01",
        },
        {
            "trip_id": never_flagged,
            "action": "exclude",
            "reason": "test",
            "analyst": "x",
            "date": "2026-01-01",
        },
    ]
    out = fit_all(y13, synth.segments, decisions, run_id="b", code_version="t", models=("hybrid",), kfolds=0)
    s2 = _year_fleet(out.screening, 2013)
    final = s2.sort_values("iteration").groupby("trip_id").last()
    assert final.loc[drop_me, "decision"] == "keep" and final.loc[drop_me, "decided_by"] == "analyst"
    assert final.loc[keep_me, "decision"] == "exclude"
    assert final.loc[never_flagged, "decision"] == "exclude" and not final.loc[never_flagged, "candidate"]


def _year_fleet(frame, year):
    return frame[key_mask(frame, "year", year) & frame["vehicle_id"].isna()]


def test_prediction_from_published_fit_reproduces_table(outputs, synth):
    for model in ("macro", "micro_2min"):
        fit = _fleet_all(outputs.fits, model).iloc[0].to_dict()
        p = _fleet_all(outputs.predictions, model)
        p = p[p["method"] == "in_sample"].set_index("trip_id")
        again = PublishedFit.from_row(fit).predict(synth.trips, synth.segments).set_index("trip_id")
        for col in ("predicted", "lower", "upper", "rel_error"):
            np.testing.assert_array_equal(again.loc[p.index, col].to_numpy(), p[col].to_numpy())


def test_intervals_contain_prediction_and_out_of_sample_reported(outputs):
    p = outputs.predictions
    assert ((p["lower"] <= p["predicted"]) & (p["predicted"] <= p["upper"])).all()
    assert set(p["method"]) == {"in_sample", "year_ahead", "year_back", "kfold"}
    acc = outputs.accuracy.query("subset == 'all'").set_index(["model", "method"])
    for model in PAPER_MODELS:  # the extended model is not estimable on these trips (above)
        for method in ("year_ahead", "year_back", "kfold"):
            row = acc.loc[(model, method)]
            assert np.isfinite(row["mape_pct"]) and row["mape_pct"] < 25
            assert 0 <= row["coverage_90"] <= row["coverage_95"] <= row["coverage_99"] <= 1


def test_provenance_on_every_table(outputs):
    for name in ("coefficients", "fits", "screening", "predictions", "accuracy"):
        frame = getattr(outputs, name)
        assert {"run_id", "code_version", "data_start", "data_end"} <= set(frame.columns), name
        assert (frame["run_id"] == "test-run").all()


def test_fragment_split_by_lapse_is_excluded_without_residual_flag(synth):
    t = synth.trips.copy()
    clean = t.index[t["label"] == "clean"][:3]
    t["split_by_lapse"] = False
    t.loc[clean, "split_by_lapse"] = True
    out = fit_all(t, None, None, run_id="r", code_version="t", kfolds=0, models=("hybrid",), vehicles=False)
    s = _fleet_all(out.screening, "hybrid")
    ex = s[(s["decision"] == "exclude") & (s["rule"] == "severe_evidence")]
    assert set(t.loc[clean, "trip_id"]) <= set(ex["trip_id"])
    assert ex[ex["trip_id"].isin(t.loc[clean, "trip_id"])]["evidence"].str.contains("split_by_lapse").all()


def test_fit_all_reads_its_inputs_and_never_writes_them(synth, outputs):
    # fit_all reads the caller's segments without a copy (a fleet's would double the stage's memory):
    # after the fits they must be the rows a fresh draw of the same synthetic data gives.
    fresh = make_synthetic(800, seed=1)
    assert len(outputs.predictions)  # the fixture's fits ran on synth
    pd.testing.assert_frame_equal(synth.segments, fresh.segments, check_exact=True)
    pd.testing.assert_frame_equal(synth.trips, fresh.trips, check_exact=True)
