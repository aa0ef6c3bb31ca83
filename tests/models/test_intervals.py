"""Intervals that hold by trip size: the variance model of the trip error, on synthetic known truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from pipelines.models import fit_all
from pipelines.models.published import PublishedFit
from pipelines.models.terms import key_mask, variance_inputs
from pipelines.models.validation import covered

from .synthetic import HYBRID_TRUTH

# The trip error's true variance, kWh²: per trip, per km and per (°C·h) of climate use.
TRUE_VAR = {"constant": 0.002, "distance_km": 0.004, "aux": 0.02}


def heteroskedastic_trips(n: int, seed: int) -> pd.DataFrame:
    """Hybrid-model trips whose error variance grows with distance and climate use (known truth)."""
    rng = np.random.default_rng(seed)
    km = rng.gamma(1.5, 14.0, n).clip(0.3, 120)
    speed = rng.uniform(20, 90, n)
    hours = km / speed
    ambient = rng.uniform(-5, 30, n)
    hvac = rng.uniform(0, 1, n)
    aux = np.abs(20 - ambient) * hvac * hours
    x = {
        "distance_km": km,
        "kinetic": km * rng.uniform(1500, 9000, n),
        "aero": km * (speed * rng.uniform(0.9, 1.3, n)) ** 2,
        "aux": aux,
        "climb_m": km * rng.uniform(0, 10, n),
    }
    x["descent_m"] = x["climb_m"] * rng.uniform(0.8, 1.2, n)
    column = {"distance": "distance_km", "kinetic": "kinetic", "aero": "aero", "aux": "aux"}
    column |= {"climb": "climb_m", "descent": "descent_m"}
    mean = HYBRID_TRUTH["constant"] + sum(HYBRID_TRUTH[t] * x[c] for t, c in column.items())
    sd = np.sqrt(TRUE_VAR["constant"] + TRUE_VAR["distance_km"] * km + TRUE_VAR["aux"] * aux)
    year = rng.choice([2013, 2014], n)
    date = pd.to_datetime([f"{y}-01-01" for y in year]) + pd.to_timedelta(rng.integers(0, 365, n), unit="D")
    return pd.DataFrame(
        {
            "trip_id": [f"v:{i}" for i in range(n)],
            "vehicle_id": "v",
            "date": date.date,
            "year": year,
            "duration_h": hours,
            "mean_ambient_c": ambient,
            "hvac_share": hvac,
            "energy_kwh": mean + rng.normal(0, 1, n) * sd,
            **x,
        }
    )


@pytest.fixture(scope="module")
def run():
    trips = heteroskedastic_trips(3000, seed=4)
    out = fit_all(
        trips, None, None, run_id="i", code_version="t", models=("hybrid",), vehicles=False, kfolds=0
    )
    return trips, out


def test_variance_model_recovers_the_known_error_variance(run):
    """Per trip, the fitted variance is the true one (distance and duration are collinear here, so
    the test is on the variance, not on how the fit splits it between them)."""
    trips, out = run
    fit = PublishedFit.from_row(out.fits[key_mask(out.fits, "year", 2013)].iloc[0].to_dict())
    assert fit.var_model is not None
    x = variance_inputs(trips)
    fitted = x.to_numpy(float) @ np.array([fit.var_model[k] for k in x.columns])
    true = sum(v * (1.0 if k == "constant" else trips[k].to_numpy()) for k, v in TRUE_VAR.items())
    ratio = fitted / true
    assert 0.85 < np.median(ratio) < 1.15
    assert np.quantile(ratio, 0.05) > 0.6 and np.quantile(ratio, 0.95) < 1.6
    assert fit.var_model["aux"] == pytest.approx(TRUE_VAR["aux"], rel=0.5)


def test_coverage_by_trip_energy_holds_on_held_out_trips(run):
    """Year-ahead 99 % coverage in every energy bin; the constant-variance interval fails on long trips."""
    trips, out = run
    acc = out.accuracy.query("method == 'year_ahead'").set_index("subset")
    for subset in ("energy < 1 kWh", "energy 1-2.5 kWh", "energy 2.5-5 kWh", "energy > 5 kWh"):
        assert acc.loc[subset, "n"] > 50, subset
        assert 0.97 <= acc.loc[subset, "coverage_99"] <= 1.0, (subset, acc.loc[subset, "coverage_99"])
    assert abs(acc.loc["all", "coverage_90"] - 0.90) < 0.03

    fit = PublishedFit.from_row(out.fits[key_mask(out.fits, "year", 2013)].iloc[0].to_dict())
    constant = dataclasses.replace(fit, var_model=None)
    test = trips[trips["year"] == 2014]
    p = constant.predict(test).assign(df=constant.df)
    big = p["measured_kwh"].to_numpy() > 5
    assert covered(p[big], 0.99).mean() < 0.95  # what the variance model repairs


def test_a_trip_without_variance_inputs_falls_back_to_the_constant_variance(run):
    trips, out = run
    fit = PublishedFit.from_row(out.fits[key_mask(out.fits, "year", 2013)].iloc[0].to_dict())
    p = fit.predict(trips.iloc[:5].drop(columns=["duration_h"]))  # no duration: variance unknown
    np.testing.assert_allclose(p["se_pred"], np.sqrt(p["se_mean"] ** 2 + fit.sigma2))
    q = fit.predict(trips.iloc[:5])
    assert not np.allclose(q["se_pred"], p["se_pred"])
