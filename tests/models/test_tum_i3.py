"""The real TUM i3 trips go through ingest and the warehouse and every model fits and reports honestly.

Twenty trips cannot support a sound fit (five trips per parameter): the fits must say so, not fail.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from pipelines.models import MODEL_TERMS, fit_all
from pipelines.models.tables import render_year

duckdb = pytest.importorskip("duckdb")
TUM = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "tum_i3"


@pytest.mark.slow
@pytest.mark.skipif(not TUM.is_dir(), reason="TUM i3 sample not available")
def test_tum_trips_fit_and_report(tmp_path):
    vehicle = tmp_path / "landing" / "i3"
    vehicle.mkdir(parents=True)
    for f in TUM.iterdir():
        (vehicle / f.name).symlink_to(f)
    (vehicle / "vehicle.toml").write_text('format = "tum_i3"\ntimezone = "Europe/Berlin"\nmass_kg = 1365.0\n')
    cmd = [sys.executable, "-m", "pipelines.cli", "run", "--landing", str(tmp_path / "landing")]
    subprocess.run([*cmd, "--home", str(tmp_path / "home")], capture_output=True, timeout=300)
    con = duckdb.connect(str(tmp_path / "home" / "warehouse.duckdb"), read_only=True)
    trips, segments = con.sql("select * from trips").df(), con.sql("select * from segments").df()
    con.close()
    # One file = one trip (the publisher cut them), each spanning its whole file.
    assert len(trips) == len(list(TUM.glob("Trip*.csv*")))
    out = fit_all(trips, segments, None, run_id="tum", code_version="test", kfolds=0)
    every = out.fits[out.fits["vehicle_id"].isna() & out.fits["year"].isna()].set_index("model")
    for model in MODEL_TERMS:
        assert every.loc[model, "status"] == "too_few_trips", every.loc[model, ["status", "why"]]
        assert 0 < every.loc[model, "adj_r2"] <= 1
    text = render_year(out.coefficients, None)
    assert "too_few_trips" in text and "Model 2 hybrid" in text
