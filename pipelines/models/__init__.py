"""Energy-consumption regression models (De Cauwer et al., Energies 2015): fits, screening, predictions.

Pure domain functions; the Dagster assets and the warehouse writes live elsewhere and call these.
The names below load on first use (PEP 562): the definitions import the light modules of this package
(``pipelines.models.names``) in every Dagster process, and scipy and statsmodels only where a model is
fitted or predicted.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pipelines.models.api import ModelOutputs, fit_all
    from pipelines.models.predict import predict_energy
    from pipelines.models.published import PublishedFit, predict_from_fit
    from pipelines.models.screening import ScreeningRules, load_decisions
    from pipelines.models.terms import MODEL_TERMS, MODELS, TERMS

_HOME = {
    "ModelOutputs": "api",
    "fit_all": "api",
    "predict_energy": "predict",
    "PublishedFit": "published",
    "predict_from_fit": "published",
    "ScreeningRules": "screening",
    "load_decisions": "screening",
    "MODEL_TERMS": "terms",
    "MODELS": "terms",
    "TERMS": "terms",
}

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


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOME])
