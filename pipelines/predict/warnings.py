"""Warnings for a trip whose inputs lie outside what its fit saw (``fits.input_ranges_json``).

A fit is only known inside the range of every input it was fitted on: the model terms, and the raw
trip (and, for micro models, segment) inputs that reach the terms only together (ambient through aux,
duration through aero and aux). Each warning names the input as the user gave it (the command-line
flag of a macro input), its value, and the fitted range.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pipelines.models.published import PublishedFit
from pipelines.models.terms import (
    MODEL_TERMS,
    design_matrix,
    is_micro,
    range_inputs,
    segment_minutes,
    term_column,
    units,
)
from pipelines.predict.fits import describe_key
from pipelines.predict.inputs import comfort_c

__all__ = ["range_warnings"]

# What each term is made of, for warnings that name the user's inputs, and its unit.
_TERM_TEXT: dict[str, tuple[str, str]] = {
    "distance": ("distance", "km"),
    "aero": ("Σv²Δs (speed² × distance)", "(km/h)²·km"),
    "aux": ("|{comfort} − ambient| × HVAC share × duration", "°C·h"),
    "kinetic": ("Σ|Δv²| (speed changes)", "(km/h)²"),
    "kinetic_pos": ("Σ positive Δv² (accelerations)", "(km/h)²"),
    "kinetic_neg": ("Σ negative Δv² (decelerations)", "(km/h)²"),
    "climb": ("climb", "m"),
    "descent": ("descent", "m"),
}

# Raw inputs (``input_ranges_json`` keys ``trip.<name>``/``segment.<name>``): label, unit, display scale.
_RAW_TEXT: dict[str, tuple[str, str, float]] = {
    "distance_km": ("distance", "km", 1.0),
    "duration_h": ("duration", "min", 60.0),  # shown in minutes, as --duration-min takes it
    "mean_speed_kmh": ("mean speed", "km/h", 1.0),
    "mean_ambient_c": ("ambient", "°C", 1.0),
    "hvac_share": ("HVAC share", "", 1.0),
}


def _farthest(v: np.ndarray, idx: np.ndarray, lo: float, hi: float) -> float:
    """Of the values ``v[idx]`` (outside [lo, hi]), the one farthest from the range's middle."""
    return float(v[idx[np.argmax(np.abs(v[idx] - (lo + hi) / 2))]])


def _in_segments(model: str, rows: pd.DataFrame, idx: np.ndarray) -> str:
    seg = int(rows["segment_index"].iloc[idx[0]])
    return f" in {len(idx)} of {len(rows)} {segment_minutes(model)}-min segment(s) (e.g. segment {seg})"


def _raw_warnings(
    model: str,
    ranges: Mapping[str, list[float]],
    key: str,
    rows: pd.DataFrame,
    flags: Mapping[str, str] | None,
    outside: dict[str, list[int]],
) -> list[str]:
    """Warnings for the raw inputs (``trip.*``, ``segment.*`` keys) outside their fitted range.

    A raw input that is itself the fitted unit's term column (distance of a trip-level model, a
    segment's distance for micro) is already warned about as that term, so it is not repeated. Segment
    keys also mark the segments in ``outside`` (under the input's name) for the segment table.
    """
    values = range_inputs(model, rows)
    level = "segment" if is_micro(model) else "trip"
    same_as_term = {term_column(model, t) for t in MODEL_TERMS[model][1:] if t in ranges}
    out: list[str] = []
    for rkey, (lo, hi) in ranges.items():
        scope, _, name = rkey.partition(".")
        if not name or rkey not in values.columns:
            continue  # a term key (handled above), or an input these rows do not carry
        if scope == level and name in same_as_term:
            continue
        v = values[rkey].to_numpy(float)
        idx = np.flatnonzero((v < lo) | (v > hi))
        if scope == "trip":
            idx = idx[:1]  # micro rows repeat the trip's value on every segment
        if not len(idx):
            continue
        label, unit, scale = _RAW_TEXT.get(name, (name, "", 1.0))
        flag = (flags or {}).get(name)
        label += f" ({flag})" if flag and scope == "trip" else f" ({rkey})"
        worst = _farthest(v, idx, lo, hi)
        where = ""
        if scope == "segment":
            outside[name] = list(idx)
            where = _in_segments(model, rows, idx)
        u = f" {unit}" if unit else ""
        out.append(
            f"{label}: {worst * scale:.4g}{u}{where} is outside the range the fit {key} saw, "
            f"[{lo * scale:.4g}, {hi * scale:.4g}]{u}; the prediction extrapolates"
        )
    return out


def range_warnings(
    fit: PublishedFit,
    trip: pd.DataFrame,
    segments: pd.DataFrame | None,
    flags: Mapping[str, str] | None = None,
) -> tuple[list[str], pd.Series | None]:
    """Warnings for every input outside the fit's published ``input_ranges``.

    First the model terms, then the raw trip (and, for micro models, segment) inputs. ``flags`` names
    the command-line flag of a raw input (macro). Also returns, per micro segment, which terms or
    inputs were outside (None for trip models).
    """
    model = fit.model
    ranges = fit.input_ranges
    key = describe_key(model, fit.year, fit.vehicle_id)
    out: list[str] = []
    seg_flags = None
    rows = units(model, trip, segments)  # the trip itself for trip-level models
    x = design_matrix(model, rows)
    outside = {t: [] for t in x.columns}
    for term, (lo, hi) in ranges.items():
        if term not in x.columns:
            continue
        v = x[term].to_numpy(float)
        idx = np.flatnonzero((v < lo) | (v > hi))
        outside[term] = list(idx)
        if not len(idx):
            continue
        worst = _farthest(v, idx, lo, hi)
        what, unit = _TERM_TEXT.get(term, (term, ""))
        what = what.format(comfort=f"{comfort_c():g}")
        if model == "macro" and term == "aero":
            what = "⟨v⟩²·distance (mean speed² × distance)"
        where = _in_segments(model, rows, idx) if is_micro(model) else ""
        label = term if what == term else f"{term} = {what}"
        out.append(
            f"{label}: {worst:.4g} {unit}{where} is outside the range the fit {key} saw, "
            f"[{lo:.4g}, {hi:.4g}] {unit}; the prediction extrapolates"
        )
    # The fit knows ambient temperature only through aux; say which ambient that range allows here.
    t = trip.iloc[0]
    if "aux" in ranges and "mean_ambient_c" in trip and float(t.get("hvac_share") or 0) > 0:
        lo, hi = ranges["aux"]
        scale = float(t["hvac_share"]) * float(t["duration_h"])
        comfort = comfort_c()
        if not is_micro(model) and outside.get("aux"):
            own = "" if "trip.mean_ambient_c" in ranges else " (the fit publishes no range of ambient itself)"
            out.append(
                f"ambient {float(t['mean_ambient_c']):.3g} °C with HVAC share {float(t['hvac_share']):.2f} over "
                f"{float(t['duration_h']) * 60:.0f} min puts aux outside the fitted range; with this HVAC use and "
                f"duration aux stays inside it only for ambient {comfort - hi / scale:.3g} to {comfort + hi / scale:.3g} °C"
                f"{own}"
            )
    out += _raw_warnings(model, ranges, key, rows, flags, outside)
    if is_micro(model):
        seg_flags = pd.Series([""] * len(rows), dtype=object)
        for term, idx in outside.items():
            for i in idx:
                seg_flags.iloc[i] = ",".join([s for s in (seg_flags.iloc[i], term) if s])
    return out, seg_flags
