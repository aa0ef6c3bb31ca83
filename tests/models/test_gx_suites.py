"""The GX suites for ``coefficients`` and ``predictions`` pass on real outputs and catch broken ones."""

from __future__ import annotations

import pytest

from pipelines.models import fit_all
from pipelines.models.checks import term_set_problems

from .synthetic import make_synthetic

gx = pytest.importorskip("pipelines.quality.gx")


@pytest.fixture(scope="module")
def outputs():
    s = make_synthetic(300, seed=11)
    return fit_all(s.trips, s.segments, None, run_id="r", code_version="t", kfolds=3, vehicles=False)


def _failed(outcome) -> set[str]:
    return {f.expectation for f in outcome.failures}


def test_suites_pass_on_fit_all_outputs(outputs):
    for name, frame in (("coefficients", outputs.coefficients), ("predictions", outputs.predictions)):
        outcome = gx.validate_frame(frame, name)
        assert not outcome.failures, (name, outcome.failures)


def test_suites_catch_broken_tables(outputs):
    c = outputs.coefficients.copy()
    c = c.drop(index=c.index[(c["model"] == "hybrid") & (c["term"] == "aero")][:1])  # incomplete term set
    c.loc[c.index[0], "adj_r2"] = 1.5
    c.loc[c.index[1], "b"] = float("inf")
    c.loc[c.index[2], "n_terms"] = 3
    outcome = gx.validate_frame(c, "coefficients")
    columns = {(f.expectation, f.column) for f in outcome.failures}
    assert ("expect_column_values_to_be_between", "adj_r2") in columns
    assert ("expect_column_values_to_be_between", "b") in columns
    assert ("expect_column_pair_values_to_be_equal", "n_terms") in {
        (f.expectation, f.column or "n_terms") for f in outcome.failures
    }
    # Lost rows are only visible by recounting: the table-level check does that.
    problems = term_set_problems(c)
    assert ((problems["model"] == "hybrid") & problems["missing"].str.contains("aero")).any()
    assert term_set_problems(outputs.coefficients).empty
    p = outputs.predictions.copy()
    p.loc[p.index[0], "upper"] = p.loc[p.index[0], "predicted"] - 1
    assert "expect_column_pair_values_a_to_be_greater_than_b" in _failed(gx.validate_frame(p, "predictions"))
