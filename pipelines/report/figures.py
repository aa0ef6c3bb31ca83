"""Figures of the report (paper Figs. 3-15 and ours), as matplotlib figures and base64 PNG.

Every function takes published tables (pandas) and returns a ``matplotlib.figure.Figure``; nothing is
shown or written. The Agg backend is forced: the pipeline runs headless.
"""

from __future__ import annotations

import base64
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy import stats

from pipelines.models.published import PublishedFit
from pipelines.models.terms import fit_key_mask, key_mask, trip_design


def to_png_base64(fig: Figure, dpi: int = 100) -> str:
    """PNG of a figure as base64 text (for ``<img src="data:image/png;base64,...">`` and Markdown)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _fleet_in_sample(predictions: pd.DataFrame, model: str, year=None) -> pd.DataFrame:
    p = predictions[fit_key_mask(predictions, model, year, None) & (predictions["method"] == "in_sample")]
    return p[~p["excluded"].astype(bool)]


def fleet_predictions(predictions: pd.DataFrame, model: str, method: str = "in_sample") -> pd.DataFrame:
    """The fleet fit's predictions of one model and method, screened-out trips left out.

    In-sample: the all-years fit only (each trip once); year-ahead and k-fold: every year's or fold's.
    """
    p = predictions[key_mask(predictions, "model", model) & (predictions["method"] == method)]
    p = p[key_mask(p, "vehicle_id", None) & ~p["excluded"].astype(bool)]
    return p[p["year"].isna()] if method == "in_sample" else p


def interval_width(predictions: pd.DataFrame, models=("macro", "hybrid", "micro_2min")) -> Figure:
    """Half-widths of the confidence and of the prediction interval relative to the prediction (Fig. 5).

    Two labelled panels at the predictions' level: the confidence interval of the mean prediction
    (t·se_mean, what the paper's Fig. 5 and its "within 5 % above 5 kWh" describe: how well the
    coefficients are known) and the prediction interval of one trip (t·se_pred, where a new trip's
    measured energy falls). The dashed line marks the paper's 5 %.
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    level = None
    for model in models:
        p = _fleet_in_sample(predictions, model)
        if p.empty:
            continue
        level = float(p["level"].iloc[0]) if "level" in p else 0.99
        t = stats.t.ppf(0.5 + level / 2.0, p["df"].to_numpy(float))
        scale = p["predicted"].abs().to_numpy()
        for ax, se in ((axes[0], p["se_mean"]), (axes[1], p["se_pred"])):
            ax.scatter(p["predicted"], t * se.to_numpy() / scale * 100, s=6, alpha=0.5, label=model)
    pct = f"{round((level or 0.99) * 100)} %"
    titles = (f"Confidence interval of the mean, {pct}", f"Prediction interval of a trip, {pct}")
    for ax, title, top in zip(axes, titles, (10, 100), strict=True):
        ax.axhline(5, color="grey", lw=0.8, ls="--")
        ax.set(xlabel="predicted energy (kWh)", ylabel="half-width (% of prediction)", ylim=(0, top))
        ax.set_title(title)
        if ax.get_legend_handles_labels()[0]:
            ax.legend()
    fig.suptitle("Interval half-widths relative to the prediction (all years, fleet)")
    return fig


def relative_error_vs_energy(predictions: pd.DataFrame, model: str, method: str = "in_sample") -> Figure:
    """Relative error (measured − predicted)/measured against consumed energy (Figs. 6, 8, 11)."""
    p = fleet_predictions(predictions, model, method)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.scatter(p["measured_kwh"], p["rel_error"] * 100, s=6, alpha=0.5)
    for y in (-25, 25):
        ax.axhline(y, color="grey", lw=0.8, ls="--")
    ax.axhline(0, color="black", lw=0.6)
    ax.set(xlabel="consumed energy (kWh)", ylabel="relative error (%)", ylim=(-100, 100))
    ax.set_title(f"Relative error, {model} ({method.replace('_', '-')})")
    return fig


def error_histograms(
    predictions: pd.DataFrame, models=("macro", "hybrid", "micro_2min"), method="in_sample"
) -> Figure:
    """Distribution of relative errors per model (Figs. 7, 10)."""
    fig, axes = plt.subplots(1, len(models), figsize=(4 * len(models), 3.2), sharey=True)
    for ax, model in zip(np.atleast_1d(axes), models, strict=True):
        p = fleet_predictions(predictions, model, method)
        e = (p["rel_error"] * 100).clip(-100, 100).dropna()
        ax.hist(e, bins=np.linspace(-100, 100, 41), color="tab:blue", alpha=0.8)
        ax.set(title=model, xlabel="relative error (%)")
    np.atleast_1d(axes)[0].set_ylabel("trips")
    fig.suptitle(f"Relative error distribution ({method.replace('_', '-')})")
    return fig


def term_shares(fits: pd.DataFrame, trips: pd.DataFrame, model: str = "macro") -> Figure:
    """Per-trip share of the auxiliary and the constant terms in the predicted energy (Figs. 3-4)."""
    fit = fits[fit_key_mask(fits, model, None, None)]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    if fit.empty or fit["status"].iloc[0] == "not_estimable":
        return fig
    published = PublishedFit.from_row(fit.iloc[0])
    params = dict(zip(published.terms, published.params, strict=True))
    x = trip_design(model, trips, None)
    total = sum(x[t] * b for t, b in params.items())
    for ax, term, title in ((axes[0], "aux", "auxiliaries"), (axes[1], "constant", "constant")):
        if term not in params:
            ax.set_title(f"{title}: not estimated")
            continue
        share = (x[term] * params[term] / total * 100).replace([np.inf, -np.inf], np.nan).dropna()
        ax.hist(share.clip(-10, 100), bins=40, color="tab:orange")
        ax.set(
            title=f"Share of the {title} term per trip ({model})",
            xlabel="% of predicted energy",
            ylabel="trips",
        )
    return fig


def regen_share(trips: pd.DataFrame) -> Figure:
    """Distribution of regenerated / traction energy per trip (Fig. 12)."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    share = pd.to_numeric(trips["regen_share"], errors="coerce").dropna() * 100
    ax.hist(share.clip(0, 60), bins=40, color="tab:green")
    ax.axvline(share.mean(), color="black", lw=0.8, ls="--", label=f"mean {share.mean():.1f} %")
    ax.set(xlabel="regenerated / traction energy (%)", ylabel="trips", title="Regenerated share per trip")
    ax.legend()
    return fig


QUADRANTS = {
    "I": "traction, accelerating",
    "II": "traction, decelerating",
    "III": "regen, decelerating",
    "IV": "regen, accelerating",
}


def quadrant_table(telemetry: pd.DataFrame) -> pd.DataFrame:
    """Counts and energy per quadrant of (acceleration, battery power) at 1 Hz (paper section 5)."""
    a = pd.to_numeric(telemetry["accel_mps2"], errors="coerce")
    p = pd.to_numeric(telemetry["battery_power_kw"], errors="coerce")
    ok = a.notna() & p.notna()
    a, p = a[ok], p[ok]
    q = np.select([(p >= 0) & (a >= 0), (p >= 0) & (a < 0), (p < 0) & (a < 0)], ["I", "II", "III"], "IV")
    frame = pd.DataFrame({"quadrant": q, "kwh": p / 3600.0})
    out = (
        frame.groupby("quadrant")["kwh"]
        .agg(["size", "sum"])
        .rename(columns={"size": "seconds", "sum": "energy_kwh"})
    )
    out["meaning"] = out.index.map(QUADRANTS)
    return out.reindex(list(QUADRANTS)).fillna({"seconds": 0, "energy_kwh": 0.0})


def four_quadrants(telemetry: pd.DataFrame, max_points: int = 200_000) -> Figure:
    """Acceleration against battery power at 1 Hz with the quadrants marked (Fig. 13)."""
    t = telemetry[["accel_mps2", "battery_power_kw"]].dropna()
    if len(t) > max_points:  # a scatter of a million points says no more and takes seconds
        t = t.sample(max_points, random_state=0)
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    ax.hexbin(t["accel_mps2"], t["battery_power_kw"], gridsize=80, bins="log", cmap="viridis", mincnt=1)
    ax.axhline(0, color="black", lw=0.6)
    ax.axvline(0, color="black", lw=0.6)
    for label, (x, y) in {"I": (0.7, 0.9), "II": (0.1, 0.9), "III": (0.1, 0.08), "IV": (0.7, 0.08)}.items():
        ax.text(x, y, label, transform=ax.transAxes, fontsize=12, weight="bold")
    ax.set(xlabel="acceleration (m/s²)", ylabel="battery power (kW, + = discharge)", xlim=(-3, 3))
    ax.set_title("Four-quadrant operation (1 Hz)")
    return fig


def cmf_histograms(trips: pd.DataFrame, segments: pd.DataFrame | None, minutes: int = 2) -> Figure:
    """CMF in (m/s)²/m for trips and for segments (Figs. 14-15)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2), sharex=True)
    bins = np.linspace(0, 2, 41)
    axes[0].hist(
        pd.to_numeric(trips["cmf"], errors="coerce").dropna().clip(0, 2), bins=bins, color="tab:purple"
    )
    axes[0].set(title="CMF, trips", xlabel="CMF ((m/s)²/m)", ylabel="count")
    if segments is not None and len(segments):
        s = segments[segments["segment_minutes"] == minutes]
        axes[1].hist(
            pd.to_numeric(s["cmf"], errors="coerce").dropna().clip(0, 2), bins=bins, color="tab:purple"
        )
    axes[1].set(title=f"CMF, {minutes}-minute segments", xlabel="CMF ((m/s)²/m)")
    return fig
