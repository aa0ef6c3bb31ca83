"""Predict a planned trip's energy from one published fit (macro: basic inputs; hybrid/micro: a trace).

The numbers come from :meth:`pipelines.models.published.PublishedFit.predict` (and, per micro segment,
:meth:`~pipelines.models.published.PublishedFit.predict_units`) on the published ``fits`` row: what made
the ``predictions`` table, so the same inputs give the same prediction and interval. This module adds
the terms' shares and the range warnings (:mod:`pipelines.predict.warnings`) to the rows
:mod:`pipelines.predict.inputs` assembles, and renders the result (:class:`Prediction`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipelines.models.published import PublishedFit
from pipelines.models.terms import MODEL_TERMS, is_micro, segment_minutes, trip_design, units
from pipelines.predict.fits import describe_key
from pipelines.predict.inputs import (
    MACRO_ARGS,
    TripInputs,
    macro_inputs,
    trace_inputs,
    trip_inputs,
    with_trip_year,
)
from pipelines.predict.warnings import range_warnings

__all__ = [
    "Prediction",
    "json_records",
    "levels_of",
    "predict_macro",
    "predict_trace",
    "predict_trip_rows",
    "predict_trips",
]


def levels_of(levels: Sequence[float] | None) -> list[float]:
    """Interval levels as fractions, 0.99 first (always reported), duplicates removed.

    Accepts fractions (0.9) or percentages (90).
    """
    out = [0.99]
    for raw in levels or []:
        level = float(raw) / 100.0 if float(raw) > 1.0 else float(raw)
        if not 0.0 < level < 1.0:
            raise ValueError(f"--level {raw}: an interval level must lie in (0, 1) or (0, 100) %")
        if all(abs(level - seen) > 1e-12 for seen in out):
            out.append(level)
    return out


def _pct(level: float) -> str:
    return f"{level * 100:g}"


def _json_safe(v: Any) -> Any:
    # numpy scalars → Python, NaN → None (JSON has no NaN).
    if isinstance(v, np.generic):
        v = v.item()
    return None if isinstance(v, float) and math.isnan(v) else v


def json_records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows as dicts with JSON-safe values (NaN → None, numpy scalars → Python)."""
    return [{k: _json_safe(v) for k, v in rec.items()} for rec in frame.to_dict(orient="records")]


def _fit_info(fit: PublishedFit) -> dict[str, Any]:
    keep = ("model", "year", "vehicle_id", "status", "why", "n", "n_trips", "adj_r2", "df", "data_start",
            "data_end", "run_id", "source")  # fmt: skip
    row = fit.to_row()
    return {k: _json_safe(row.get(k)) for k in keep}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


@dataclass
class Prediction:
    """One trip's prediction, with what it came from. ``to_dict`` is the ``--json`` output."""

    fit: dict[str, Any]
    inputs: dict[str, Any]
    energy_kwh: float
    se_pred_kwh: float
    intervals: dict[float, tuple[float, float]]
    distance_km: float
    shares: dict[str, float]
    contributions_kwh: dict[str, float]
    extrapolated: bool
    warnings: list[str] = field(default_factory=list)
    segments: pd.DataFrame | None = None

    @property
    def wh_per_km(self) -> float | None:
        """Predicted Wh per km (None for a zero distance)."""
        return self.energy_kwh * 1000 / self.distance_km if self.distance_km > 0 else None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict: energy, intervals per level (kWh and Wh/km), shares, warnings, segments."""
        per_km = 1000 / self.distance_km if self.distance_km > 0 else None
        out: dict[str, Any] = {
            "model": self.fit["model"],
            "fit": self.fit,
            "inputs": self.inputs,
            "energy_kwh": self.energy_kwh,
            "se_pred_kwh": self.se_pred_kwh,
            "intervals": [
                {
                    "level": level,
                    "lower_kwh": lo,
                    "upper_kwh": hi,
                    "lower_wh_per_km": lo * per_km if per_km else None,
                    "upper_wh_per_km": hi * per_km if per_km else None,
                }
                for level, (lo, hi) in self.intervals.items()
            ],
            "distance_km": self.distance_km,
            "wh_per_km": self.wh_per_km,
            "shares": self.shares,
            "contributions_kwh": self.contributions_kwh,
            "extrapolated": self.extrapolated,
            "warnings": self.warnings,
        }
        if self.segments is not None:
            out["segments"] = json_records(self.segments)
        return out

    def to_text(self) -> str:
        """The human-readable report ``ev-energy predict`` prints."""
        f = self.fit
        lines = [
            f"{f['model']} model — fit {describe_key(f['model'], f['year'], f['vehicle_id'])}: "
            f"{f['n_trips']} trips, adj. R² {f['adj_r2']:.3f}, data {f['data_start']} to {f['data_end']}",
            f"  from {f['source']}",
            "inputs: " + ", ".join(f"{k} {_fmt(v)}" for k, v in self.inputs.items()),
            f"energy: {self.energy_kwh:.3f} kWh",
        ]
        for level, (lo, hi) in self.intervals.items():
            lines.append(f"  {_pct(level)} % prediction interval: {lo:.3f} to {hi:.3f} kWh")
        if self.wh_per_km is not None:
            per_km = 1000 / self.distance_km
            lo, hi = self.intervals[0.99]
            lines.append(
                f"per km: {self.wh_per_km:.0f} Wh/km over {self.distance_km:.2f} km "
                f"(99 %: {lo * per_km:.0f} to {hi * per_km:.0f} Wh/km)"
            )
        lines.append("share of each term (B·x / predicted energy):")
        for term, share in self.shares.items():
            lines.append(f"  {term:<12} {share * 100:7.1f} %  {self.contributions_kwh[term]:8.3f} kWh")
        if self.segments is not None:
            lines.append(f"segments ({segment_minutes(f['model'])} min), each with its own 99 % interval:")
            lines.append("  idx  start_min  km      kWh     99 % interval      Wh/km  outside fitted range")
            for r in self.segments.itertuples():
                wh = (
                    f"{r.wh_per_km:6.0f}"
                    if r.wh_per_km is not None and not pd.isna(r.wh_per_km)
                    else "     -"
                )
                lines.append(
                    f"  {r.segment_index:>3}  {r.start_min:9.1f}  {r.distance_km:6.2f}  {r.energy_kwh:6.3f}  "
                    f"{r.lower_99:6.3f} to {r.upper_99:6.3f}  {wh}  {r.outside_range or ''}"
                )
        for w in self.warnings:
            lines.append(f"warning: {w}")
        return "\n".join(lines)


def predict_trips(
    fit: PublishedFit | Mapping[str, Any],
    trips: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    levels: Sequence[float] | None = None,
) -> pd.DataFrame:
    """Predict many trips with one published fit: the ``predictions`` columns, plus one interval per level.

    ``trips`` needs ``trip_id`` and the model's term columns (``docs/contracts.md``); micro models take
    the trips' ``segments``. Returns ``trip_id, n_segments, predicted, se_mean, se_pred, lower, upper``
    (99 %), ``extrapolated``, ``lower_<pct>``/``upper_<pct>`` per level, and ``measured_kwh``/``rel_error``
    when ``trips`` has ``energy_kwh``. Exactly what the model stage computes for those rows.
    """
    fit = PublishedFit.of(fit)
    lv = levels_of(levels)
    trips = with_trip_year(trips)
    base = fit.predict(trips, segments, level=0.99)
    for level in lv:
        other = base if level == 0.99 else fit.predict(trips, segments, level=level)
        base[f"lower_{_pct(level)}"] = other["lower"].to_numpy()
        base[f"upper_{_pct(level)}"] = other["upper"].to_numpy()
    return base


def predict_trip_rows(
    fit: PublishedFit | Mapping[str, Any],
    trip: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    levels: Sequence[float] | None = None,
    inputs: dict[str, Any] | None = None,
    warnings: Sequence[str] = (),
    flags: Mapping[str, str] | None = None,
) -> Prediction:
    """One trip (a one-row ``trips`` frame, and its ``segments`` for micro) → :class:`Prediction`.

    ``inputs``: what the report shows as the inputs (default: the trip's own columns);
    ``flags``: the command-line flag of each raw input, named in range warnings (macro inputs).
    """
    if len(trip) != 1:
        raise ValueError(f"predict_trip_rows takes one trip, got {len(trip)}")
    fit = PublishedFit.of(fit)
    lv = levels_of(levels)
    trip = with_trip_year(trip)
    model = fit.model
    if is_micro(model):
        if segments is None or segments.empty:
            raise ValueError(f"{model} needs the trip's segments")
        minutes = segment_minutes(model)
        segments = segments[segments["segment_minutes"] == minutes].copy()
    row = predict_trips(fit, trip, segments, levels=lv).iloc[0]
    design = trip_design(model, trip, segments).iloc[0]
    contrib = {term: float(design[term] * b) for term, b in zip(fit.terms, fit.params, strict=True)}
    energy = float(row["predicted"])
    shares = {k: (v / energy if energy else float("nan")) for k, v in contrib.items()}
    notes = list(warnings)
    if fit.status != "ok":
        notes.append(f"the fit is marked {fit.status}: {fit.why or ''}")
    dropped = [t for t in MODEL_TERMS[model] if t not in fit.terms]
    if dropped:
        notes.append(f"terms not estimated in this fit (no variation in its data): {', '.join(dropped)}")
    range_notes, seg_flags = range_warnings(fit, trip, segments, flags)
    notes += range_notes
    seg_out = None
    if is_micro(model):
        seg_out = _segment_table(fit, trip, segments, lv, seg_flags)
    return Prediction(
        fit=_fit_info(fit),
        inputs=inputs if inputs is not None else trip_inputs(trip.iloc[0], model),
        energy_kwh=energy,
        se_pred_kwh=float(row["se_pred"]),
        intervals={lvl: (float(row[f"lower_{_pct(lvl)}"]), float(row[f"upper_{_pct(lvl)}"])) for lvl in lv},
        distance_km=float(trip["distance_km"].iloc[0]),
        shares=shares,
        contributions_kwh=contrib,
        extrapolated=bool(row["extrapolated"]) or bool(range_notes),
        warnings=notes,
        segments=seg_out,
    )


def _segment_table(
    fit: PublishedFit,
    trip: pd.DataFrame,
    segments: pd.DataFrame,
    levels: list[float],
    flags: pd.Series | None,
) -> pd.DataFrame:
    """Per segment: energy, its own (marginal) interval from the segment residual variance σ², shares."""
    model = fit.model
    seg = units(model, trip, segments)
    x = fit.design(seg)
    start = pd.to_datetime(trip["start_ts"].iloc[0]) if "start_ts" in trip else None
    out = pd.DataFrame({"segment_index": seg["segment_index"].to_numpy(int)})
    if start is not None and "start_ts" in seg:
        out["start_min"] = (pd.to_datetime(seg["start_ts"]) - start).dt.total_seconds().to_numpy() / 60
    else:
        out["start_min"] = seg["segment_index"].to_numpy(float) * segment_minutes(model)
    out["duration_min"] = seg["duration_h"].to_numpy(float) * 60
    out["distance_km"] = seg["distance_km"].to_numpy(float)
    out["partial"] = seg["partial"].to_numpy(bool) if "partial" in seg else False
    for i, level in enumerate(levels):
        # One segment on its own: its residual variance is σ² (no within-trip sum), same covariance.
        p = fit.predict_units(seg, level=level)
        if i == 0:
            out["energy_kwh"] = p["predicted"].to_numpy()
            out["se_pred_kwh"] = p["se_pred"].to_numpy()
        out[f"lower_{_pct(level)}"] = p["lower"].to_numpy()
        out[f"upper_{_pct(level)}"] = p["upper"].to_numpy()
    with np.errstate(divide="ignore", invalid="ignore"):
        out["wh_per_km"] = np.where(
            out["distance_km"] > 0, out["energy_kwh"] * 1000 / out["distance_km"], np.nan
        )
        for j, term in enumerate(fit.terms):
            out[f"share_{term}"] = x[:, j] * fit.params[j] / out["energy_kwh"].to_numpy()
    out["outside_range"] = flags.to_numpy() if flags is not None else ""
    return out


def _predict(fit: PublishedFit, given: TripInputs, levels: Sequence[float] | None) -> Prediction:
    return predict_trip_rows(
        fit,
        given.trip,
        given.segments,
        levels=levels,
        inputs=given.inputs,
        warnings=given.warnings,
        flags=given.flags,
    )


def predict_macro(
    fit: PublishedFit | Mapping[str, Any],
    *,
    distance_km: float,
    duration_min: float,
    ambient_c: float,
    hvac_share: float,
    climb_m: float,
    descent_m: float,
    levels: Sequence[float] | None = None,
    idle_min: float = 0.0,
) -> Prediction:
    """Macro-model prediction from the basic inputs of a planned trip (the paper's macro use case).

    ``duration_min`` is the driving time; ``idle_min`` the car on, standing, before leaving and after
    arriving (climate), which adds to the aux term's time, not to the mean speed.
    """
    fit = PublishedFit.of(fit)
    values = (distance_km, duration_min, idle_min, ambient_c, hvac_share, climb_m, descent_m)
    args = dict(zip(MACRO_ARGS, values, strict=True))
    return _predict(fit, macro_inputs(fit.model, args), levels)


def predict_trace(
    fit: PublishedFit | Mapping[str, Any],
    trace: Path | str | pd.DataFrame,
    *,
    ambient_c: float | None = None,
    hvac_share: float | None = None,
    levels: Sequence[float] | None = None,
    park_h: float | None = None,
    soc_start_pct: float | None = None,
    net_elevation_m: float | None = None,
    regen_cap_share: float | None = None,
) -> Prediction:
    """Prediction for the trip in a trace (any model; hybrid, micro and extended need one).

    The trip and segment regressors are computed by the warehouse SQL on the trace
    (:func:`pipelines.predict.trace.trace_regressors`). ``ambient_c`` and ``hvac_share`` (0 or 1: HVAC off
    or on for the whole trace) stand in for trace columns that are absent. The extended model also
    needs ``park_h`` and ``soc_start_pct`` (refused without them; a known ``regen_cap_share`` of the
    trip stands in for the SOC), optionally ``net_elevation_m``.
    """
    fit = PublishedFit.of(fit)
    extended = {
        "park_h": park_h,
        "soc_start_pct": soc_start_pct,
        "net_elevation_m": net_elevation_m,
        "regen_cap_share": regen_cap_share,
    }
    given = trace_inputs(fit.model, trace, ambient_c=ambient_c, hvac_share=hvac_share, extended=extended)
    return _predict(fit, given, levels)
