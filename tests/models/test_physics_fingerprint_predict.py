"""Physics checks, fingerprints (refit only what new data touches) and micro interval coverage."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipelines.models import fit_all, predict_energy
from pipelines.models.fit import fit_ols
from pipelines.models.physics import physics_checks
from pipelines.models.published import PublishedFit
from pipelines.models.terms import key_mask, units, with_year

from .synthetic import make_synthetic


@pytest.fixture(scope="module")
def synth():
    return make_synthetic(500, seed=4)


def test_physics_checks_pass_on_physical_truth_and_fail_on_flipped_sign(synth):
    out = fit_all(
        synth.trips,
        synth.segments,
        None,
        run_id="r",
        code_version="t",
        kfolds=0,
        models=("macro", "hybrid"),
        vehicles=False,
    )
    checks = physics_checks(out.coefficients, mass_kg=1700)
    assert set(checks["severity"]) == {"warn"}
    signs = checks[checks["check"].str.startswith("sign_") | (checks["check"] == "descent_below_climb")]
    assert signs["passed"].all(), signs[~signs["passed"]]
    # Truth: net slope (5e-3 + 3e-3)/2 = 4e-3 kWh/m over 1700·9.81/3.6e6 = 4.63e-3: 0.86.
    net = checks[checks["check"] == "climb_efficiency"]
    assert net["value"].between(0.8, 0.95).all() and net["passed"].all(), net
    flat = out.coefficients.copy()
    flat.loc[flat["term"].isin(["climb", "descent"]), "b"] /= 2  # the attenuated slope of noisy altitude
    halved = physics_checks(flat, mass_kg=1700)
    assert not halved.loc[halved["check"] == "climb_efficiency", "passed"].any()
    bad = out.coefficients.copy()
    bad.loc[bad["term"] == "descent", "b"] *= -1
    flipped = physics_checks(bad)
    assert not flipped.loc[flipped["check"] == "sign_descent", "passed"].any()


def test_new_day_of_2014_refits_2014_and_all_years_only(synth):
    t = synth.trips
    last_day = t.loc[t["year"] == 2014, "date"].max()
    before = t[t["date"] != last_day]
    kw = dict(run_id="r1", code_version="t", kfolds=0, models=("hybrid", "micro_5min"), vehicles=False)
    first = fit_all(before, synth.segments, None, **kw)
    second = fit_all(t, synth.segments, None, previous=first, **{**kw, "run_id": "r2"})
    reused = set(second.reused)
    assert reused == {("hybrid", 2013, None), ("micro_5min", 2013, None)}
    fits = second.fits.set_index(["model", "year"])
    # Reused rows keep the run that produced them; refitted rows carry the new run.
    assert fits.loc[("hybrid", 2013), "run_id"] == "r1"
    assert fits[fits.index.get_level_values("year").isna()]["run_id"].eq("r2").all()
    fresh = fit_all(t, synth.segments, None, **{**kw, "run_id": "r2"})
    pd.testing.assert_series_equal(
        second.fits.sort_values(["model", "year"])["fingerprint"].reset_index(drop=True),
        fresh.fits.sort_values(["model", "year"])["fingerprint"].reset_index(drop=True),
    )
    same = second.coefficients.merge(fresh.coefficients, on=["model", "year", "vehicle_id", "term"])
    np.testing.assert_allclose(same["b_x"], same["b_y"], rtol=1e-12)


def test_decision_changes_fingerprint_of_its_trips_only(synth):
    kw = dict(run_id="r", code_version="t", kfolds=0, models=("hybrid",), vehicles=False)
    a = fit_all(synth.trips, synth.segments, None, **kw)
    trip = synth.trips.loc[synth.trips["year"] == 2013, "trip_id"].iloc[0]
    dec = [{"trip_id": trip, "action": "exclude", "reason": "test", "analyst": "x", "date": "2026-01-01"}]
    b = fit_all(synth.trips, synth.segments, dec, **kw)
    fa, fb = a.fits.set_index("year")["fingerprint"], b.fits.set_index("year")["fingerprint"]
    assert fa.loc[2014] == fb.loc[2014]
    assert fa.loc[2013] != fb.loc[2013]


def test_too_few_trips_is_marked_not_published_as_sound(synth):
    small = synth.trips.head(20)
    out = fit_all(
        small,
        synth.segments,
        None,
        run_id="r",
        code_version="t",
        kfolds=0,
        models=("hybrid",),
        vehicles=False,
        years=[2013],
    )
    c = out.coefficients
    assert (c["status"] != "ok").all()
    assert c["why"].str.contains("trips for 7 parameters").all()


def test_dropped_constant_term_is_not_estimable_but_fit_stays(synth):
    t = synth.trips.assign(aux=0.0)
    out = fit_all(t, None, None, run_id="r", code_version="t", kfolds=0, models=("macro",), vehicles=False)
    c = out.coefficients
    aux = c[c["term"] == "aux"]
    assert aux["b"].isna().all() and (aux["term_status"] == "dropped").all()
    assert (out.fits["status"] == "ok").all()
    assert out.fits["dropped_terms"].eq("aux").all()


def test_micro_trip_intervals_need_within_trip_correlation():
    """With correlated segment errors, clustered intervals cover at nominal rate; independent ones do not."""
    s = make_synthetic(
        1200,
        seed=7,
        corrupt_share=0,
        genuine_share=0,
        constant_per="segment",
        sigma_trip=0.25,
        sigma_minute=0.01,
    )
    trips = with_year(s.trips)
    train, test = trips[trips["year"] == 2013], trips[trips["year"] == 2014]
    fit = fit_ols("micro_2min", units("micro_2min", train, s.segments))
    assert fit.within_trip_rho > 0.3
    p = PublishedFit.from_fit(fit, {"model": "micro_2min"}).predict(test, s.segments, level=0.99)
    inside = ((p["measured_kwh"] >= p["lower"]) & (p["measured_kwh"] <= p["upper"])).mean()
    assert inside >= 0.97, inside
    from pipelines.models.terms import trip_design

    x = trip_design("micro_2min", test, s.segments)
    naive = predict_energy(
        x[fit.terms].to_numpy(),
        fit.params,
        fit.cov,
        fit.sigma2,
        fit.df_resid,
        n_segments=x["n_segments"].to_numpy(),
        rho=0.0,
        level=0.99,
    )
    measured = test.set_index("trip_id").loc[x.index, "energy_kwh"].to_numpy()
    naive_inside = ((measured >= naive["lower"]) & (measured <= naive["upper"])).mean()
    assert naive_inside < inside - 0.05, (naive_inside, inside)


def test_trip_model_interval_coverage_matches_nominal():
    s = make_synthetic(1200, seed=8, corrupt_share=0, genuine_share=0)
    trips = with_year(s.trips)
    fit = fit_ols("hybrid", trips[trips["year"] == 2013])
    published = PublishedFit.from_fit(fit, {"model": "hybrid"})
    p = published.predict(trips[trips["year"] == 2014])
    for level, lo in ((0.9, 0.85), (0.99, 0.97)):
        q = published.predict(trips[trips["year"] == 2014], level=level)
        inside = ((q["measured_kwh"] >= q["lower"]) & (q["measured_kwh"] <= q["upper"])).mean()
        assert lo <= inside <= min(1.0, level + 0.05), (level, inside)
    assert p["rel_error"].abs().median() < 0.1
    assert key_mask(p, "trip_id", p["trip_id"].iloc[0]).sum() == 1


def test_not_estimable_fit_publishes_empty_parameters(synth):
    tiny = synth.trips.head(6)
    out = fit_all(
        tiny,
        None,
        None,
        run_id="r",
        code_version="t",
        kfolds=0,
        models=("macro",),
        vehicles=False,
        years=[int(tiny["year"].iloc[0])],
    )
    f = out.fits
    assert (f["status"] == "not_estimable").any()
    row = f[f["status"] == "not_estimable"].iloc[0]
    assert (row["params_json"] == "{}" and row["adj_r2"] is None) or pd.isna(row["adj_r2"])
    assert out.coefficients.loc[out.coefficients["status"] == "not_estimable", "b"].isna().all()


RAW_KEYS = ("distance_km", "duration_h", "mean_speed_kmh", "mean_ambient_c", "hvac_share")


def test_fits_publish_raw_input_ranges_and_predictions_flag_them(synth):
    """Raw trip (and, for micro, segment) inputs get published ranges; a cold trip with the climate off
    (aux = 0, every term inside its range) is flagged as extrapolated from them."""
    import json

    trips = with_year(synth.trips)
    trips = trips[trips["trip_id"].isin(trips["trip_id"].iloc[:300])]
    cold = trips.iloc[[0]].assign(trip_id="cold", mean_ambient_c=trips["mean_ambient_c"].min() - 20)
    cold = cold.assign(hvac_share=0.0, aux=0.0)
    for model in ("macro", "micro_2min"):
        fit = fit_ols(model, units(model, trips, synth.segments))
        published = PublishedFit.from_fit(fit, {"model": model})
        ranges = published.input_ranges
        expected = {f"trip.{k}" for k in RAW_KEYS} | {t for t in fit.terms if t != "constant"}
        if model == "micro_2min":  # the synthetic segments carry no ambient/HVAC: those are left out
            have = [k for k in RAW_KEYS if k in synth.segments or k == "mean_speed_kmh"]
            expected |= {f"segment.{k}" for k in have}
        assert set(ranges) == expected
        amb = trips["mean_ambient_c"]
        assert ranges["trip.mean_ambient_c"] == [amb.min(), amb.max()]
        speed = trips["distance_km"] / trips["duration_h"]
        assert ranges["trip.mean_speed_kmh"] == [speed.min(), speed.max()]
        row = published.to_row()
        in_sample = PublishedFit.from_row(row).predict(trips, synth.segments)
        assert not in_sample["extrapolated"].any()  # the fitted trips are inside by construction
        seg = synth.segments
        cold_seg = seg[seg["trip_id"] == trips["trip_id"].iloc[0]].assign(trip_id="cold", aux=0.0)
        p = PublishedFit.from_row(row).predict(cold, pd.concat([seg, cold_seg]))
        assert p["extrapolated"].all(), model
        # A fit published before the raw ranges (term keys only) still predicts and flags terms only.
        old = {**row, "input_ranges_json": json.dumps({t: ranges[t] for t in ranges if "." not in t})}
        assert not PublishedFit.from_row(old).predict(cold, pd.concat([seg, cold_seg]))["extrapolated"].any()


def test_fingerprint_sees_raw_inputs_that_move_no_term(synth):
    """Ambient changes with the climate off move no term but change the published ranges: refit."""
    from pipelines.models.fingerprint import fit_fingerprint
    from pipelines.models.screening import ScreeningRules, rules_json

    trips = with_year(synth.trips)
    warm = trips.assign(hvac_share=0.0, aux=0.0)
    colder = warm.assign(mean_ambient_c=warm["mean_ambient_c"] - 5)
    rj, none = rules_json(ScreeningRules()), pd.DataFrame()
    for model in ("macro", "micro_5min"):
        a = fit_fingerprint(model, None, None, units(model, warm, synth.segments), warm, none, rj)
        b = fit_fingerprint(model, None, None, units(model, colder, synth.segments), colder, none, rj)
        assert a != b, model


def test_fingerprint_sees_every_column_screening_weighs(synth):
    """Screening's evidence columns are the fingerprint's: changing any one of them refits (no stale reuse)."""
    from pipelines.models.fingerprint import fit_fingerprint
    from pipelines.models.screening import EVIDENCE_COLUMNS, ScreeningRules, rules_json, trip_evidence

    trips = with_year(synth.trips).assign(split_by_lapse=0)
    rj, none = rules_json(ScreeningRules()), pd.DataFrame()
    base = fit_fingerprint("macro", None, None, trips, trips, none, rj)
    first = trips.index[0]
    for col in EVIDENCE_COLUMNS:
        changed = trips.copy()
        if col in ("speed_source", "vehicle_id"):
            changed[col] = changed[col].astype(object)
            changed.loc[first, col] = "can" if col == "speed_source" else "other"
        else:
            changed[col] = changed[col].astype(float)
            changed.loc[first, col] = changed.loc[first, col] + 1.0
        assert fit_fingerprint("macro", None, None, trips, changed, none, rj) != base, col
    # ...and trip_evidence reads no other column: a column outside the list changes no evidence.
    noise = trips.assign(n_samples=trips["n_samples"] + 1, label="x")
    pd.testing.assert_frame_equal(
        trip_evidence(noise, ScreeningRules()), trip_evidence(trips, ScreeningRules())
    )


def test_fingerprint_is_by_value_not_by_type(synth):
    """The same values in another type fit the same; a null (not zero) or a last-bit change refits."""
    from pipelines.models.fingerprint import fit_fingerprint
    from pipelines.models.screening import ScreeningRules, rules_json

    trips = with_year(synth.trips)
    rj, none = rules_json(ScreeningRules()), pd.DataFrame()

    def fp(t: pd.DataFrame) -> str:
        return fit_fingerprint("macro", None, None, t, t, none, rj)

    base, first = fp(trips), trips.index[0]
    retyped = trips.assign(
        n_samples=trips["n_samples"].astype("Int64"), lapse_count=trips["lapse_count"] * 1.0
    )
    assert fp(retyped) == base
    nulled = trips.assign(energy_kwh=trips["energy_kwh"].astype(float))
    nulled.loc[first, "energy_kwh"] = np.nan
    zeroed = nulled.fillna({"energy_kwh": 0.0})
    assert len({fp(nulled), fp(zeroed), base}) == 3
    nudged = trips.copy()
    nudged.loc[first, "distance_km"] = np.nextafter(nudged.loc[first, "distance_km"], np.inf)
    assert fp(nudged) != base


def test_a_rerun_reads_only_the_predictions_it_reuses(synth, tmp_path):
    """The stage's previous outputs carry no predictions: fit_all asks for those of the fits it
    reuses, from the warehouse (sql/previous_predictions.sql), and publishes what a run holding the
    whole previous table publishes."""
    from dataclasses import replace

    from pipelines.models.stage import load_previous, replace_table
    from pipelines.warehouse import Warehouse
    from pipelines.warehouse.store import read_table

    t = synth.trips
    last_day = t.loc[t["year"] == 2014, "date"].max()
    kw = dict(code_version="t", kfolds=5, models=("hybrid", "micro_5min"), vehicles=False)
    first = fit_all(t[t["date"] != last_day], synth.segments, None, run_id="r1", **kw)
    warehouse = Warehouse(tmp_path)
    with warehouse.connect() as con:
        for name in ("screening", "fits", "coefficients", "predictions", "accuracy"):
            replace_table(con, name, getattr(first, name))
        lazy = load_previous(con, warehouse)
        # What a run holding the whole previous table reuses from: the same outputs, every prediction read.
        eager = replace(lazy, predictions=read_table(con, "predictions"), predictions_of=None)
    assert lazy.predictions.empty and len(eager.predictions) == len(first.predictions)
    asked = []
    read = lazy.predictions_of

    def predictions_of(keys, cv_models):
        asked.append((sorted(keys, key=str), sorted(cv_models)))
        return read(keys, cv_models)

    lazy = replace(lazy, predictions_of=predictions_of)
    for trips, reused, cv in [
        (t, [("hybrid", 2013, None), ("micro_5min", 2013, None)], []),  # a new day of 2014
        (t[t["date"] != last_day], None, ["hybrid", "micro_5min"]),  # nothing new: all reused
    ]:
        asked.clear()
        want = fit_all(trips, synth.segments, None, run_id="r2", previous=eager, **kw)
        got = fit_all(trips, synth.segments, None, run_id="r2", previous=lazy, **kw)
        assert asked == [(sorted(want.reused if reused is None else reused, key=str), cv)]
        for name in ("fits", "coefficients", "screening", "predictions", "accuracy"):
            pd.testing.assert_frame_equal(getattr(got, name), getattr(want, name), check_dtype=False)
