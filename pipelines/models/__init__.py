"""Energy-consumption regression models (De Cauwer et al., Energies 2015): fits, screening, predictions.

Pure domain functions; the Dagster assets and the warehouse writes live elsewhere and call these.
"""

from pipelines.models.api import ModelOutputs, fit_all
from pipelines.models.predict import predict_energy
from pipelines.models.published import PublishedFit, predict_from_fit
from pipelines.models.screening import ScreeningRules, load_decisions
from pipelines.models.terms import MODEL_TERMS, MODELS, TERMS

__all__ = [
    "MODELS",
    "MODEL_TERMS",
    "TERMS",
    "ModelOutputs",
    "PublishedFit",
    "ScreeningRules",
    "fit_all",
    "load_decisions",
    "predict_energy",
    "predict_from_fit",
]
