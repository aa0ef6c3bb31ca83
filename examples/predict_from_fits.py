"""Predict a planned trip's energy from a run's published fits, in a few lines of Python.

    .venv/bin/python examples/predict_from_fits.py data/home/published/fits.parquet

``fits.parquet`` is what the pipeline publishes (``HOME/published/``): one row per model, year and vehicle.
Nothing here needs the warehouse or Dagster: the file alone is enough to plan trips (docs/predict.md).
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

from pipelines.predict import load_fit, predict_macro

# A planned trip: 25 km in 40 minutes on a cold morning with the heating on 80 % of the time.
PLANNED = {
    "distance_km": 25.0,
    "duration_min": 40.0,
    "ambient_c": 5.0,
    "hvac_share": 0.8,
    "climb_m": 120.0,
    "descent_m": 110.0,
}


def main(fits_path: Path) -> None:
    fits = pd.read_parquet(fits_path)
    fleet = fits[fits["vehicle_id"].isna()]
    print(f"{len(fits)} published fits in {fits_path}; fleet fits:")
    print(fleet[["model", "year", "status", "n_trips", "adj_r2"]].to_string(index=False), end="\n\n")

    fit = load_fit("macro", year=None, vehicle=None, fits=fits)  # the macro model, all years, fleet
    prediction = predict_macro(fit, **PLANNED, levels=[0.9])
    print(prediction.to_text(), end="\n\n")
    low, high = prediction.intervals[0.9]
    print(f"plan for {prediction.energy_kwh:.2f} kWh (90 %: {low:.2f} to {high:.2f} kWh)")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "data/home/published/fits.parquet"))
