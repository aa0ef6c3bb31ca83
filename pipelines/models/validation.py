"""Out-of-sample accuracy, which the paper did not do: year-ahead and k-fold cross-validation.

Both predict trips with :meth:`pipelines.models.published.PublishedFit.predict`, exactly as the
published predictions are made, and are scored with :func:`accuracy`.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from pipelines.models.fit import fit_ols
from pipelines.models.published import PublishedFit, finite_or_none
from pipelines.models.terms import units

LEVELS = (0.90, 0.95, 0.99)


def fold_of(trip_ids: pd.Series | np.ndarray, k: int) -> np.ndarray:
    """Deterministic fold per trip from a hash of its id (stable across runs and row orders)."""
    return np.array([int(hashlib.sha256(str(t).encode()).hexdigest()[:8], 16) % k for t in trip_ids])


def kfold_predictions(
    model: str, trips: pd.DataFrame, segments: pd.DataFrame | None, *, k: int = 5, level: float = 0.99
) -> pd.DataFrame:
    """Predict each trip from a fit on the other k−1 folds (trips are the unit: segments stay together).

    ``trips`` should already be the screened set (the in-sample fit's included trips): corrupted
    measurements would make any model look wrong.
    """
    folds = fold_of(trips["trip_id"], k)
    out = []
    for f in range(k):
        train, test = trips[folds != f], trips[folds == f]
        if test.empty:
            continue
        fit = fit_ols(model, units(model, train, segments))
        if fit.status == "not_estimable":
            continue
        published = PublishedFit.from_fit(fit, {"model": model})
        pred = published.predict(test, segments, level=level)
        pred["fold"] = f
        pred["df"] = finite_or_none(published.df)  # as a fits row holds it
        out.append(pred)
    return pd.concat(out, ignore_index=True) if out else pd.DataFrame()


def covered(pred: pd.DataFrame, level: float) -> np.ndarray:
    """Whether each measured value lies in its ``level`` prediction interval (from se_pred and df)."""
    t = stats.t.ppf(0.5 + level / 2.0, pred["df"].to_numpy(float))
    return np.abs(pred["measured_kwh"] - pred["predicted"]).to_numpy() <= t * pred["se_pred"].to_numpy()


def accuracy(pred: pd.DataFrame, group: list[str]) -> pd.DataFrame:
    """MAPE, bias and interval coverage per group of a predictions frame.

    ``mape_pct`` = mean |rel_error|·100, ``bias_pct`` = mean rel_error·100 (positive: under-predicted),
    ``coverage_XX`` = share of trips inside their XX % interval. Trips with |measured| < 0.05 kWh are left
    out of the relative metrics (a relative error of a near-zero measurement says nothing).
    """
    rows: list[dict[str, Any]] = []
    for key, g in pred.groupby(group, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        rel = g.loc[g["measured_kwh"].abs() >= 0.05, "rel_error"]
        err = g["measured_kwh"] - g["predicted"]
        row = dict(zip(group, key, strict=True))
        row.update(
            n=len(g),
            mape_pct=float(rel.abs().mean() * 100),
            median_ape_pct=float(rel.abs().median() * 100),
            bias_pct=float(rel.mean() * 100),
            mae_kwh=float(err.abs().mean()),
            rmse_kwh=float(np.sqrt((err**2).mean())),
        )
        for level in LEVELS:
            row[f"coverage_{round(level * 100)}"] = float(covered(g, level).mean())
        rows.append(row)
    return pd.DataFrame(rows)
