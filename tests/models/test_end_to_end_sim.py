"""End to end on a few simulated weeks: simulator → ingest → warehouse (``ev-energy run``) → fit_all.

Checks the brief's acceptance points against the simulator's truth labels on a small sample: every
model fits for both years and all years, hybrid beats macro, signs hold for significant macro and hybrid
terms, the
screening removes the trips the simulator marks ``should_reject`` and (almost) none of the others.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from pipelines.models import MODEL_TERMS, fit_all
from pipelines.models.physics import physics_checks
from pipelines.models.terms import key_mask

duckdb = pytest.importorskip("duckdb")
CLI = [sys.executable, "-m", "pipelines.cli"]


@pytest.fixture(scope="module")
def warehouse(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("e2e")
    sim = [*CLI, "simulate", "--out", str(base / "landing"), "--truth", str(base / "truth")]
    sim += ["--start", "2013-12-10", "--end", "2014-01-20", "--no-progress"]
    subprocess.run(sim, check=True, capture_output=True, timeout=120)
    run = [*CLI, "run", "--landing", str(base / "landing"), "--home", str(base / "home")]
    subprocess.run(run, check=True, capture_output=True, timeout=300)
    return base


@pytest.mark.slow
def test_simulated_weeks_fit_screen_and_check(warehouse):
    con = duckdb.connect(str(warehouse / "home" / "warehouse.duckdb"), read_only=True)
    trips, segments = con.sql("select * from trips").df(), con.sql("select * from segments").df()
    con.close()
    out = fit_all(trips, segments, None, run_id="e2e", code_version="test", kfolds=3)
    fleet = out.fits[out.fits["vehicle_id"].isna()]
    for model in MODEL_TERMS:
        for year in (2013, 2014, None):
            row = fleet[key_mask(fleet, "model", model) & key_mask(fleet, "year", year)]
            assert row["status"].iloc[0] in ("ok", "too_few_trips"), row[["status", "why"]]
    r2 = fleet[fleet["year"].isna()].set_index("model")["adj_r2"]
    assert r2["hybrid"] > r2["macro"]
    # Six weeks cannot pin down every term (elevation is weak here): the sign must hold where the
    # coefficient is significant; the two-year default run is where all of them must hold.
    coef = out.coefficients
    significant = coef[(coef["p_value"] < 0.01) & coef["model"].isin(["macro", "hybrid"])]
    checks = physics_checks(significant)
    signs = checks[checks["year"].isna() & checks["check"].str.startswith("sign_")]
    assert len(signs) >= 6
    assert signs["passed"].all(), signs[~signs["passed"]]

    truth = pd.read_parquet(warehouse / "truth" / "trips.parquet")
    t = trips.assign(start_ts=pd.to_datetime(trips["start_ts"], utc=True)).sort_values("start_ts")
    tt = truth.assign(start_ts=pd.to_datetime(truth["start_ts"], utc=True)).sort_values("start_ts")
    tt = tt[["vehicle_id", "start_ts", "label"]].rename(columns={"start_ts": "truth_ts"})
    matched = pd.merge_asof(
        t,
        tt,
        left_on="start_ts",
        right_on="truth_ts",
        by="vehicle_id",
        direction="nearest",
        tolerance=pd.Timedelta("10min"),
    )
    label = matched.set_index("trip_id")["label"]
    s = out.screening
    s = s[key_mask(s, "model", "hybrid") & s["year"].isna() & s["vehicle_id"].isna()]
    excluded = set(s.loc[s["decision"] == "exclude", "trip_id"])
    reject = set(label.index[label == "should_reject"])
    ok = set(label.index[label.isin(["clean", "benign_fault"])])
    assert reject, "the simulator's default faults should produce trips to reject"
    assert len(excluded & reject) >= 0.9 * len(reject)
    assert len(excluded & ok) <= max(1, 0.02 * len(ok))
