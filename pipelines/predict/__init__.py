"""Predict a planned trip's energy from the published coefficients (``ev-energy predict``).

Public API:

- :func:`load_fit` — the published fit (:class:`pipelines.models.PublishedFit`) of a model, year
  (None = all years) and vehicle (None = fleet), from ``HOME/warehouse.duckdb`` or a published
  ``fits.parquet``; :class:`FitNotUsableError`.
- :func:`predict_macro` — macro model from distance, duration, ambient, HVAC share, climb, descent.
- :func:`predict_trace` — any model from a speed trace (CSV/Parquet), regressors by the warehouse SQL.
- :func:`predict_trips` — many trips (``trips``/``segments`` rows) at once, the ``predictions`` columns.
- :func:`trace_regressors` — the trip and segment rows of a trace.
- :func:`macro_trips` — ``trips`` rows of planned trips from the macro inputs (the warehouse formulas).
- :class:`Prediction` — energy, intervals, Wh/km, term shares, warnings, per-segment table; ``to_dict``,
  ``to_text``.

Modules: ``fits`` (find the fit), ``inputs`` (the rows to predict, from arguments or a trace),
``trace`` (a trace through the warehouse SQL), ``warnings`` (inputs outside the fitted ranges),
``prediction`` (the predictions and their rendering).
"""

from pipelines.predict.fits import FitNotUsableError, load_fit, read_fits
from pipelines.predict.inputs import macro_trips
from pipelines.predict.prediction import Prediction, levels_of, predict_macro, predict_trace, predict_trips
from pipelines.predict.trace import read_trace, trace_regressors

__all__ = [
    "FitNotUsableError",
    "Prediction",
    "levels_of",
    "load_fit",
    "macro_trips",
    "predict_macro",
    "predict_trace",
    "predict_trips",
    "read_fits",
    "read_trace",
    "trace_regressors",
]
