"""The extended model on synthetic known truth: its terms are recovered, its intervals hold by trip
size on held-out trips, and terms the data does not vary drop out cleanly (as on the TUM i3 logs)."""

from __future__ import annotations

import numpy as np
import pytest

from pipelines.models import fit_all
from pipelines.models.evidence import kept_terms, term_evidence
from pipelines.models.physics import physics_checks
from pipelines.models.terms import EXTENDED_TERMS, key_mask

from .synthetic import EXTENDED_TRUTH, extended_trips


@pytest.fixture(scope="module")
def run():
    trips = extended_trips(5000, seed=11)
    out = fit_all(
        trips, None, None, run_id="x", code_version="t", models=("extended",), vehicles=False, kfolds=0
    )
    return trips, out


def test_known_coefficients_are_recovered(run):
    """Every term's B within 3.5 heteroskedasticity-robust (HC3) standard errors of the truth (the
    errors grow with distance: the classical SE is too small for the long trips' terms); the warm-up,
    the regen cap and the net elevation within 10 % of it."""
    _, out = run
    c = out.coefficients
    c = c[key_mask(c, "year", None)].set_index("term")
    assert list(c.index) == list(EXTENDED_TERMS)
    for term, truth in EXTENDED_TRUTH.items():
        assert abs(c.loc[term, "b"] - truth) < 3.5 * c.loc[term, "se_hc3"], (term, c.loc[term, "b"], truth)
    for term in ("warmup_heat", "regen_cap", "net_elevation"):
        assert c.loc[term, "b"] == pytest.approx(EXTENDED_TRUTH[term], rel=0.10), term


def test_net_climb_slope_is_the_physical_one(run):
    _, out = run
    checks = physics_checks(out.coefficients, mass_kg=1700)
    net = checks[(checks["check"] == "climb_efficiency") & checks["year"].isna()].iloc[0]
    assert net["passed"] and net["value"] == pytest.approx(1.0, abs=0.05)
    assert "B_net_elevation" in net["detail"]


def test_coverage_by_trip_energy_holds_on_held_out_trips(run):
    """Year-ahead and year-back (trips the fit never saw): 99 % intervals cover 0.97-1.0 of the
    trips in every energy bin, and the variance model is not a constant one (it grows with size)."""
    _, out = run
    a = out.accuracy
    bins = a[a["method"].isin(["year_ahead", "year_back"]) & a["subset"].str.startswith("energy")]
    assert len(bins) == 8
    assert bins["n"].min() >= 20
    assert ((bins["coverage_99"] >= 0.97) & (bins["coverage_99"] <= 1.0)).all(), bins[
        ["subset", "coverage_99"]
    ]
    p = out.predictions[out.predictions["method"] == "year_ahead"]
    small, large = p[p["measured_kwh"] < 1], p[p["measured_kwh"] > 5]
    assert large["se_pred"].median() > 1.5 * small["se_pred"].median()


def test_terms_the_data_holds_constant_drop_out_cleanly():
    """No charge limit or SOC and no climate (the TUM i3 logs): the regen cap, warm-up, heating and
    cooling are constant zero, dropped and listed, and the rest still fits and predicts."""
    trips = extended_trips(300, seed=5, regen_logged=False, climate=False)
    out = fit_all(
        trips, None, None, run_id="x", code_version="t", models=("extended",), vehicles=False, kfolds=0
    )
    fit = out.fits[out.fits["year"].isna()].iloc[0]
    assert fit["status"] == "ok"
    dropped = fit["dropped_terms"].split(",")
    constant = {"warmup_heat", "warmup_cool", "regen_cap", "heating", "heating_cold", "cooling"}
    assert constant <= set(dropped)
    assert "not identifiable (constant in the data): " in fit["why"]
    # Beyond those, only optional terms the selection found no leave-one-out gain for (a small
    # hilliness effect on 300 trips), never a required one.
    assert set(dropped) - constant <= {"duration", "hilliness"}
    c = out.coefficients[key_mask(out.coefficients, "year", None)].set_index("term")
    assert (c.loc[dropped, "term_status"] == "dropped").all()
    assert c.loc["net_elevation", "b"] == pytest.approx(EXTENDED_TRUTH["net_elevation"], rel=0.1)
    p = out.predictions[out.predictions["method"] != "in_sample"]
    assert len(p) and np.isfinite(p["predicted"]).all()


def test_term_evidence_keeps_the_terms_that_help_and_only_those():
    """The evidence table, through the pipeline's own validation: dropping a term of the truth makes the
    held-out error worse; a term the data holds constant changes nothing."""
    trips = extended_trips(900, seed=8, climate=False)
    ev = term_evidence(trips, None, kfolds=0)
    assert ev["variant"].iloc[0] == "paper hybrid"
    gain = kept_terms(ev, "wape_year_ahead")
    for term in ("duration", "regen_cap", "net_elevation"):
        assert gain[term] > 0.1, (term, gain)
    for term in ("warmup_heat", "heating"):
        assert gain[term] == pytest.approx(0.0, abs=1e-9), (term, gain)
    full = ev[ev["variant"].str.startswith("= extended")].iloc[0]
    hybrid = ev.iloc[0]
    assert full["wape_year_ahead"] < hybrid["wape_year_ahead"]


def test_selection_keeps_the_true_terms_and_leaves_out_a_useless_one():
    """Forward selection inside the fit: on 2 000 trips every term of the truth is kept; a column of
    pure noise offered as an optional term is not."""
    from pipelines.models.fit import unhelpful_terms
    from pipelines.models.terms import design_matrix

    trips = extended_trips(2000, seed=21)
    x = design_matrix("extended", trips)
    rng = np.random.default_rng(0)
    x["noise"] = rng.normal(0, 1, len(x))
    left = unhelpful_terms(
        x, trips["energy_kwh"], ("duration", "warmup_heat", "regen_cap", "heating", "noise")
    )
    assert left == ["noise"]


def test_heating_below_the_cold_knot_is_derived_from_the_trip_inputs():
    """``heating_cold`` is not a stored column: from mean ambient, HVAC share and duration, it is
    max(5 − T, 0)·hvac·Δt (a trip at −3 °C for 2 h at half HVAC: 8 °C·h; above 5 °C: 0; an unknown
    ambient: NaN, so the row is left out rather than counted as no heating)."""
    import pandas as pd

    from pipelines.models.terms import design_matrix, with_term_columns

    trips = extended_trips(3, seed=1).drop(columns="heating_cold")
    trips["mean_ambient_c"] = [-3.0, 12.0, np.nan]
    trips["hvac_share"] = [0.5, 1.0, 1.0]
    trips["duration_h"] = [2.0, 1.0, 1.0]
    x = design_matrix("extended", trips)
    assert x["heating_cold"].iloc[0] == pytest.approx(8.0)
    assert x["heating_cold"].iloc[1] == 0.0 and pd.isna(x["heating_cold"].iloc[2])
    filled = with_term_columns(trips)
    assert filled["heating_cold"].iloc[0] == pytest.approx(8.0)


def test_a_term_non_zero_in_too_few_trips_is_not_offered():
    """Four trips below 5 °C (as on the TUM i3 logs): heating_cold would rest on them alone, so it is
    not offered to the selection; it is dropped with the reason, and the other terms still fit."""
    trips = extended_trips(400, seed=9)
    cold = np.flatnonzero(trips["heating_cold"].to_numpy() > 0)
    trips.loc[trips.index[cold[4:]], "heating_cold"] = 0.0
    out = fit_all(
        trips, None, None, run_id="x", code_version="t", models=("extended",), vehicles=False, kfolds=0
    )
    fit = out.fits[out.fits["year"].isna()].iloc[0]
    assert "heating_cold" in fit["dropped_terms"].split(",")
    assert "non-zero in fewer than 5 trips, not offered: heating_cold" in fit["why"]
    c = out.coefficients[key_mask(out.coefficients, "year", None)].set_index("term")
    assert c.loc["heating", "term_status"] == "estimated"
