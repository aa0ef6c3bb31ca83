"""Fold labels for cross-validation: deterministic, and blocked by calendar week.

Used by the out-of-sample validation (:mod:`pipelines.models.validation`) and by the cross-fitted
calibration of the extended model's intervals (:func:`pipelines.models.fit.calibrated_variance`).
"""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd


def fold_of(keys: pd.Series | np.ndarray, k: int) -> np.ndarray:
    """Deterministic fold per key from a hash of it (stable across runs and row orders)."""
    return np.array([int(hashlib.sha256(str(t).encode()).hexdigest()[:8], 16) % k for t in keys])


def week_folds(trips: pd.DataFrame, k: int) -> np.ndarray:
    """Fold of each trip, blocked by the calendar week (Monday to Sunday) of its local ``date``.

    Trips of one week share a fold: an out leg and its return, or a week of the same weather, are never
    split between training and test, which would score the model on near-copies of what it fitted.
    """
    week = pd.to_datetime(trips["date"]).dt.to_period("W-SUN").astype(str)
    return fold_of(week.to_numpy(), k)
