"""Trip energy predictions and prediction intervals: the math, :func:`predict_energy`.

:meth:`pipelines.models.published.PublishedFit.predict` feeds it a published fit, for the
``predictions`` table and ``ev-energy predict`` alike.

A trip's micro prediction is the sum of its segments' predictions, i.e. the summed design row times the
coefficients. Its residual variance is not k·σ²: segment errors within a trip are correlated (warm-up,
driver, traffic, integration error). With an exchangeable within-trip correlation ρ,
Var(Σ e) = σ²·(k + k(k−1)·ρ), and the coefficient covariance used is the trip-clustered one.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd
from scipy import stats


def predict_energy(
    x: np.ndarray,
    params: np.ndarray,
    cov: np.ndarray,
    sigma2: float,
    df: float,
    *,
    n_segments: np.ndarray | float = 1.0,
    rho: float = 0.0,
    trip_var: Mapping[str, float] | None = None,
    var_resid: np.ndarray | None = None,
    level: float = 0.99,
) -> pd.DataFrame:
    """Predicted energy and its ``level`` prediction interval for rows of a (summed) design matrix.

    Args:
        x: design rows (n, p) in the order of ``params``; for micro models, a trip's segment rows summed
            (the constant column then holds the number of segments).
        params, cov: coefficients and the covariance to propagate (classical, or clustered for micro).
        sigma2: residual variance of one fitted row (trip or segment); df: degrees of freedom for t.
        n_segments: segments per trip (1 for macro/hybrid); rho: within-trip error correlation.
        trip_var: ``{"tau2", "per_segment", "pair"}`` of a micro fit; when given it replaces σ² and ρ.
        var_resid: per row, the residual variance of a variance model (``PublishedFit.var_model``);
            where given and finite it replaces both of the above.
        level: two-sided coverage of the interval.

    Returns:
        DataFrame with ``predicted``, ``se_mean``, ``se_pred``, ``lower``, ``upper``.
    """
    x = np.atleast_2d(np.asarray(x, float))
    k = np.broadcast_to(np.asarray(n_segments, float), (x.shape[0],))
    mean = x @ np.asarray(params, float)
    var_mean = np.einsum("ij,jk,ik->i", x, np.asarray(cov, float), x)
    if trip_var is not None:
        fallback = trip_var["tau2"] + trip_var["per_segment"] * k + trip_var["pair"] * k * (k - 1.0)
    else:
        fallback = sigma2 * (k + k * (k - 1.0) * rho)
    if var_resid is None:
        var_resid = fallback
    else:
        given = np.asarray(var_resid, float)
        var_resid = np.where(np.isfinite(given), given, fallback)
    se_pred = np.sqrt(var_mean + var_resid)
    t = float(stats.t.ppf(0.5 + level / 2.0, df))
    return pd.DataFrame(
        {
            "predicted": mean,
            "se_mean": np.sqrt(var_mean),
            "se_pred": se_pred,
            "lower": mean - t * se_pred,
            "upper": mean + t * se_pred,
        }
    )
