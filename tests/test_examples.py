"""The scripts under examples/ run as an analyst would run them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from models.synthetic import make_synthetic

from pipelines.models import fit_all
from pipelines.predict import load_fit, predict_macro

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_predict_from_fits_on_a_small_published_fits_file(tmp_path: Path) -> None:
    s = make_synthetic(120, seed=11)
    out = fit_all(s.trips, s.segments, None, run_id="ex", code_version="t", kfolds=0, vehicles=False)
    fits = tmp_path / "fits.parquet"
    out.fits.to_parquet(fits)
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / "predict_from_fits.py"), str(fits)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    expected = predict_macro(
        load_fit("macro", coefficients=fits),
        distance_km=25.0,
        duration_min=40.0,
        ambient_c=5.0,
        hvac_share=0.8,
        climb_m=120.0,
        descent_m=110.0,
    )
    assert expected.energy_kwh > 0
    assert f"plan for {expected.energy_kwh:.2f} kWh" in done.stdout
    assert "macro model" in done.stdout and "fleet fits:" in done.stdout
