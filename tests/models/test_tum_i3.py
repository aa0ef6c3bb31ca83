"""The real TUM i3 trips go through ingest and the warehouse and every model fits and reports honestly.

Twenty trips (../shared) or the five vendored ones (tests/data) cannot support a sound fit (five trips per
parameter): the fits must say so, not fail. With fewer rows than parameters a fit is ``not_estimable``.
"""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

from pipelines.ingest.formats.tum import file_energy_kwh, tum_span
from pipelines.models import MODEL_TERMS, fit_all
from pipelines.models.tables import render_year

duckdb = pytest.importorskip("duckdb")


@pytest.mark.slow
def test_tum_trips_fit_and_report(tmp_path, tum_dir):
    vehicle = tmp_path / "landing" / "i3"
    vehicle.mkdir(parents=True)
    for f in tum_dir.iterdir():
        (vehicle / f.name).symlink_to(f)
    (vehicle / "vehicle.toml").write_text('format = "tum_i3"\ntimezone = "Europe/Berlin"\nmass_kg = 1365.0\n')
    cmd = [sys.executable, "-m", "pipelines.cli", "run", "--landing", str(tmp_path / "landing")]
    subprocess.run([*cmd, "--home", str(tmp_path / "home")], capture_output=True, timeout=300)
    con = duckdb.connect(str(tmp_path / "home" / "warehouse.duckdb"), read_only=True)
    trips, segments = con.sql("select * from trips").df(), con.sql("select * from segments").df()
    con.close()
    # One file = one trip (the publisher cut them), each spanning its whole file: its energy is the
    # file's ∫V·I within 0.5 % (idle seconds with the heater on at either end included).
    files = sorted(tum_dir.glob("Trip*.csv.gz"))
    assert len(trips) == len(files)
    starts = pd.to_datetime(trips["start_ts"], utc=True)
    for f in files:
        first, last = (pd.Timestamp(us, unit="us", tz="UTC") for us in tum_span(f, tum_dir))
        (kwh,) = trips.loc[(starts >= first - pd.Timedelta(seconds=1)) & (starts <= last), "energy_kwh"]
        assert kwh == pytest.approx(file_energy_kwh(f), rel=0.005), f.name
    out = fit_all(trips, segments, None, run_id="tum", code_version="test", kfolds=0)
    every = out.fits[out.fits["vehicle_id"].isna() & out.fits["year"].isna()].set_index("model")
    for model, terms in MODEL_TERMS.items():
        fit = every.loc[model]
        if fit["n"] > len(terms):
            assert fit["status"] == "too_few_trips", fit[["status", "why"]]
            assert 0 < fit["adj_r2"] <= 1
        else:  # the vendored five trips: five rows for the macro and hybrid models' 6 and 7 parameters
            # (the extended model first drops the terms the trips hold constant: "; not identifiable ...")
            assert fit["status"] == "not_estimable" and fit["why"].startswith(f"{fit['n']} rows for ")
    if len(files) >= 20:
        assert (every["status"] == "too_few_trips").all()
    text = render_year(out.coefficients, None)
    assert "too_few_trips" in text and "Model 2 hybrid" in text
