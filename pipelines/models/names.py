"""The model stage's tables, assets and checks by name, and its verdict type.

One spelling for the Dagster specs (``assets.models``) and the stage's verdicts
(``pipelines.models.stage``), in a module that imports no model code: every process that loads the
definitions (the UI's code server, the daemon, a run's worker) reads these names, and only the model
step needs scipy and statsmodels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

OUTPUT_TABLES = ("screening", "fits", "coefficients", "predictions", "accuracy")
MODEL_OUTPUTS = ("screening", "fits", "coefficients", "predictions")
COEFFICIENTS_EXPECTATIONS = "coefficients_expectations"
COEFFICIENTS_TERM_SETS = "coefficients_term_sets"
COEFFICIENTS_PHYSICS = "coefficients_physics"
PREDICTIONS_EXPECTATIONS = "predictions_expectations"
EXPECTATIONS_CHECKS = {"coefficients": COEFFICIENTS_EXPECTATIONS, "predictions": PREDICTIONS_EXPECTATIONS}


@dataclass(frozen=True)
class CheckVerdict:
    """One asset check's outcome, independent of Dagster (the asset turns it into a check result)."""

    asset: str
    name: str
    passed: bool
    severity: str  # "error" or "warn"
    metadata: dict[str, Any]
