"""PublishedFit: a fit to a ``fits`` row and back without losing a bit, and predictions from either."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pytest

from pipelines.models.fit import fit_ols
from pipelines.models.published import PublishedFit
from pipelines.models.terms import FIT_KEY, PAPER_MODELS, units, with_year
from pipelines.warehouse.sql import load_sql

from .synthetic import make_synthetic


@pytest.fixture(scope="module")
def synth():
    s = make_synthetic(300, seed=11)
    return with_year(s.trips), s.segments


def _fit(model, trips, segments):
    return fit_ols(model, units(model, trips, segments))


# The paper's five on their synthetic trips; the extended model's rows are made and re-read the same way
# by fit_all (tests/models/test_extended.py predicts through them).
@pytest.mark.parametrize("model", PAPER_MODELS)
def test_row_round_trip_is_exact_and_predicts_the_same(synth, model):
    trips, segments = synth
    published = PublishedFit.from_fit(
        _fit(model, trips, segments), {"model": model, "year": 2013, "vehicle_id": None}
    )
    row = {**published.to_row(), "fingerprint": "abc", "n_excluded": 3}
    back = PublishedFit.from_row(row)
    assert back.to_row() == row  # provenance columns ride along in `extra`, in order
    # Through pandas (what the warehouse and fits.parquet give back): NULLs become NaN/NA.
    frame_row = pd.DataFrame([row]).astype({"year": "Int64", "vehicle_id": "string"}).iloc[0]
    assert PublishedFit.from_row(frame_row).to_row() == row
    direct = published.predict(trips, segments, level=0.9)
    again = back.predict(trips, segments, level=0.9)
    pd.testing.assert_frame_equal(direct, again, check_exact=True)
    assert json.loads(row["params_json"]) == dict(
        zip(published.terms, published.params.tolist(), strict=True)
    )


def test_not_estimable_fit_publishes_empty_sets(synth):
    trips, _ = synth
    fit = fit_ols("macro", trips.head(4))
    assert fit.status == "not_estimable"
    row = PublishedFit.from_fit(fit, {"model": "macro"}).to_row()
    assert row["params_json"] == "{}" and row["se_json"] == "{}"
    assert json.loads(row["cov_json"]) == {"terms": [], "matrix": []}
    assert row["adj_r2"] is None and row["sigma2"] is None and row["trip_var_json"] is None
    assert PublishedFit.from_row(row).to_row() == row
    assert PublishedFit.from_row(row).extra == {}  # every column to_row writes is a field, none is extra


def test_row_columns_are_the_fits_table(synth):
    """to_row plus the model stage's provenance columns is exactly the fits table of the schema."""
    trips, segments = synth
    row = PublishedFit.from_fit(
        _fit("hybrid", trips, segments), dict.fromkeys(FIT_KEY, None) | {"model": "hybrid"}
    )
    schema = load_sql("schema/model_tables")
    body = re.search(r"CREATE TABLE IF NOT EXISTS fits \((.*?)\n\);", schema, re.S).group(1)
    columns = [line.split()[0] for line in body.strip().splitlines()]
    provenance = [
        "n_excluded",
        "fingerprint",
        "data_start",
        "data_end",
        "run_id",
        "code_version",
        "models_version",
    ]
    assert [*row.to_row(), *provenance] == columns


def test_predict_units_is_one_unit_with_sigma2(synth):
    trips, segments = synth
    published = PublishedFit.from_fit(_fit("micro_5min", trips, segments), {"model": "micro_5min"})
    rows = units("micro_5min", trips.head(3), segments)
    p = published.predict_units(rows)
    x = published.design(rows)
    np.testing.assert_array_equal(p["predicted"].to_numpy(), x @ published.params)
    var = np.einsum("ij,jk,ik->i", x, published.cov, x) + published.sigma2
    np.testing.assert_allclose(p["se_pred"].to_numpy(), np.sqrt(var), rtol=1e-12)
