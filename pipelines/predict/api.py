"""Predict a planned trip's energy from one published fit (macro: basic inputs; hybrid/micro: a trace).

The numbers come from :func:`pipelines.models.predict.predict_from_fit` (and, per micro segment,
:func:`pipelines.models.predict.predict_energy`) on the published ``fits`` row: the function that made the
``predictions`` table, so the same inputs give the same prediction and interval. This module only builds
the trip (and segment) rows those functions read, adds the terms' shares and the range warnings, and
renders the result.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import duckdb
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
    trip_design,
    units,
)
from pipelines.predict.fits import describe_key
from pipelines.predict.trace import trace_regressors
from pipelines.warehouse.runner import install_macros, run_sql

__all__ = [
    "Prediction",
    "levels_of",
    "macro_trips",
    "predict_macro",
    "predict_trace",
    "predict_trip_rows",
    "predict_trips",
]

MAX_MEAN_SPEED_KMH = 250.0  # above this the inputs are a typo, not a trip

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

# The macro inputs' command-line flags, so a warning names what the user typed.
MACRO_FLAGS: dict[str, str] = {
    "distance_km": "--distance-km",
    "duration_h": "--duration-min",
    "mean_ambient_c": "--ambient-c",
    "hvac_share": "--hvac-share",
    "climb_m": "--climb-m",
    "descent_m": "--descent-m",
}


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


def _with_year(trips: pd.DataFrame) -> pd.DataFrame:
    # units() attaches the trip's year to its segments; a planned trip has no year that matters.
    out = trips.copy()
    if "year" not in out.columns:
        out["year"] = pd.to_datetime(out["date"]).dt.year.astype("int64") if "date" in out.columns else 0
    return out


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
    trips = _with_year(trips)
    base = fit.predict(trips, segments, level=0.99)
    for level in lv:
        other = base if level == 0.99 else fit.predict(trips, segments, level=level)
        base[f"lower_{_pct(level)}"] = other["lower"].to_numpy()
        base[f"upper_{_pct(level)}"] = other["upper"].to_numpy()
    return base


def macro_trips(
    distance_km: Any,
    duration_h: Any,
    ambient_c: Any,
    hvac_share: Any,
    climb_m: Any,
    descent_m: Any,
    trip_id: Any = None,
) -> pd.DataFrame:
    """``trips`` rows (macro columns) from the basic inputs, scalars or arrays, checked.

    The derived columns (``mean_speed_kmh``, ``aero_macro``, ``aux``) come from :func:`planned_regressors`:
    the formulas ``sql/trips.sql`` uses, evaluated by DuckDB.
    """
    cols = {
        "distance_km": distance_km,
        "duration_h": duration_h,
        "mean_ambient_c": ambient_c,
        "hvac_share": hvac_share,
        "climb_m": climb_m,
        "descent_m": descent_m,
    }
    flags = MACRO_FLAGS
    frame = pd.DataFrame({k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in cols.items()})
    for col, flag in flags.items():
        v = frame[col].to_numpy()
        checks = {
            "a finite number": ~np.isfinite(v),
            "> 0": (v <= 0) if col in ("distance_km", "duration_h") else np.zeros(len(v), bool),
            ">= 0": (v < 0) if col in ("climb_m", "descent_m") else np.zeros(len(v), bool),
            "in [0, 1]": ((v < 0) | (v > 1)) if col == "hvac_share" else np.zeros(len(v), bool),
            "in [-60, 60] °C": (np.abs(v) > 60) if col == "mean_ambient_c" else np.zeros(len(v), bool),
        }
        for rule, bad in checks.items():
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                shown = v[i] * 60 if col == "duration_h" else v[i]
                where = f" (row {i})" if len(v) > 1 else ""
                raise ValueError(f"{flag} {shown:g}{where}: must be {rule}")
    speed = frame["distance_km"] / frame["duration_h"]
    if (speed > MAX_MEAN_SPEED_KMH).any():
        i = int(np.flatnonzero(speed > MAX_MEAN_SPEED_KMH)[0])
        raise ValueError(
            f"--distance-km {frame['distance_km'][i]:g} in --duration-min {frame['duration_h'][i] * 60:g} is a "
            f"mean speed of {speed[i]:.0f} km/h: check the units (km, minutes)"
        )
    frame = planned_regressors(frame)
    frame.insert(0, "trip_id", [f"planned:{i}" for i in range(len(frame))] if trip_id is None else trip_id)
    return frame


def _formulas() -> duckdb.DuckDBPyConnection:
    return install_macros(duckdb.connect(":memory:"))


def planned_regressors(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` plus ``mean_speed_kmh``, ``aero_macro`` and ``aux``, by the warehouse's own formulas.

    Evaluated by DuckDB with the macros of ``sql/regressors.sql`` (``sql/planned_trips.sql``), the ones
    ``sql/trips.sql`` calls: one definition, and the same floating-point operations as the trips table.
    """
    con = _formulas()
    try:
        con.register("planned", frame.assign(row_index=np.arange(len(frame))))
        out = run_sql(con, "planned_trips").df()
    finally:
        con.close()
    return out.drop(columns="row_index")


@cache
def comfort_c() -> float:
    """The comfort temperature of the aux term, °C, as ``sql/regressors.sql`` defines it."""
    con = _formulas()
    try:
        return float(run_sql(con, "comfort_temperature").fetchone()[0])
    finally:
        con.close()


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


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def json_records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    """Rows as dicts with JSON-safe values (NaN → None, numpy scalars → Python)."""
    out = []
    for rec in frame.to_dict(orient="records"):
        clean = {}
        for k, v in rec.items():
            if isinstance(v, np.generic):
                v = v.item()
            if isinstance(v, float) and math.isnan(v):
                v = None
            clean[k] = v
        out.append(clean)
    return out


def _fit_info(fit: PublishedFit) -> dict[str, Any]:
    keep = ("model", "year", "vehicle_id", "status", "why", "n", "n_trips", "adj_r2", "df", "data_start",
            "data_end", "run_id", "source")  # fmt: skip
    row = fit.to_row()
    info = {}
    for k in keep:
        v = row.get(k)
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and math.isnan(v):
            v = None
        info[k] = v
    return info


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
        worst = float(v[idx[np.argmax(np.abs(v[idx] - (lo + hi) / 2))]])
        where = ""
        if scope == "segment":
            outside[name] = list(idx)
            seg = int(rows["segment_index"].iloc[idx[0]])
            where = f" in {len(idx)} of {len(v)} {segment_minutes(model)}-min segment(s) (e.g. segment {seg})"
        u = f" {unit}" if unit else ""
        out.append(
            f"{label}: {worst * scale:.4g}{u}{where} is outside the range the fit {key} saw, "
            f"[{lo * scale:.4g}, {hi * scale:.4g}]{u}; the prediction extrapolates"
        )
    return out


def _range_warnings(
    fit: PublishedFit,
    trip: pd.DataFrame,
    segments: pd.DataFrame | None,
    flags: Mapping[str, str] | None = None,
) -> tuple[list[str], pd.Series | None]:
    """Warnings for every input outside the fit's published ``input_ranges``: the model terms, then the
    raw trip (and, for micro models, segment) inputs. ``flags`` names the command-line flag of a raw
    input (macro). Also returns, per micro segment, which terms or inputs were outside."""
    model = fit.model
    ranges = fit.input_ranges
    key = describe_key(model, fit.year, fit.vehicle_id)
    out: list[str] = []
    seg_flags = None
    rows = units(model, trip, segments) if is_micro(model) else trip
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
        what, unit = _TERM_TEXT.get(term, (term, ""))
        what = what.format(comfort=f"{comfort_c():g}")
        if model == "macro" and term == "aero":
            what = "⟨v⟩²·distance (mean speed² × distance)"
        worst = float(v[idx[np.argmax(np.abs(v[idx] - (lo + hi) / 2))]])
        where = ""
        if is_micro(model):
            where = f" in {len(idx)} of {len(v)} {segment_minutes(model)}-min segment(s) (e.g. segment {int(rows['segment_index'].iloc[idx[0]])})"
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

    ``flags``: the command-line flag of each raw input, named in range warnings (macro inputs).
    """
    if len(trip) != 1:
        raise ValueError(f"predict_trip_rows takes one trip, got {len(trip)}")
    fit = PublishedFit.of(fit)
    lv = levels_of(levels)
    trip = _with_year(trip)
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
    range_notes, seg_flags = _range_warnings(fit, trip, segments, flags)
    notes += range_notes
    seg_out = None
    if is_micro(model):
        seg_out = _segment_table(fit, trip, segments, lv, seg_flags)
    return Prediction(
        fit=_fit_info(fit),
        inputs=inputs if inputs is not None else _trip_inputs(trip.iloc[0], model),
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
    base = None
    for level in levels:
        # One segment on its own: its residual variance is σ² (no within-trip sum), same covariance.
        p = fit.predict_units(seg, level=level)
        if base is None:
            base = p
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


def _trip_inputs(t: pd.Series, model: str) -> dict[str, Any]:
    """What the trip's regressors were computed from, for the report."""
    keys = [
        "distance_km",
        "duration_h",
        "mean_speed_kmh",
        "mean_ambient_c",
        "hvac_share",
        "climb_m",
        "descent_m",
    ]
    keys += [c for c in ("aero_macro" if model == "macro" else "aero", "aux") if c not in keys]
    keys += {"hybrid": ["kinetic"]}.get(model, ["kinetic_pos", "kinetic_neg"] if is_micro(model) else [])
    out = {}
    for k in keys:
        if k in t and not pd.isna(t[k]):
            out[k] = float(t[k])
    return out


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
) -> Prediction:
    """Macro-model prediction from the basic inputs of a planned trip (the paper's macro use case)."""
    fit = PublishedFit.of(fit)
    if fit.model != "macro":
        raise ValueError(
            f"--model {fit.model} needs a trace (--trace FILE); only macro predicts from distance, time, "
            "temperature, climate use, climb and descent"
        )
    if not (isinstance(duration_min, int | float) and math.isfinite(duration_min)):
        raise ValueError(f"--duration-min {duration_min!r}: must be a finite number")
    trip = macro_trips(distance_km, duration_min / 60.0, ambient_c, hvac_share, climb_m, descent_m)
    inputs = {
        "distance_km": float(distance_km),
        "duration_min": float(duration_min),
        "ambient_c": float(ambient_c),
        "hvac_share": float(hvac_share),
        "climb_m": float(climb_m),
        "descent_m": float(descent_m),
    }
    return predict_trip_rows(
        fit,
        trip,
        None,
        levels=levels,
        inputs=inputs,
        flags={**MACRO_FLAGS, "mean_speed_kmh": "--distance-km / --duration-min"},
    )


def predict_trace(
    fit: PublishedFit | Mapping[str, Any],
    trace: Path | str | pd.DataFrame,
    *,
    ambient_c: float | None = None,
    hvac_share: float | None = None,
    levels: Sequence[float] | None = None,
) -> Prediction:
    """Prediction for the trip in a trace (any model; hybrid and micro need one).

    The trip and segment regressors are computed by the warehouse SQL on the trace
    (:func:`pipelines.predict.trace.trace_regressors`). ``ambient_c`` and ``hvac_share`` (0 or 1: HVAC off
    or on for the whole trace) stand in for trace columns that are absent.
    """
    hvac_on = None
    if hvac_share is not None:
        if hvac_share not in (0, 1):
            raise ValueError(
                f"--hvac-share {hvac_share:g}: with a trace the HVAC state is per second; give an hvac_on column, "
                "or --hvac-share 0 (off) or 1 (on) for the whole trace"
            )
        hvac_on = bool(hvac_share)
    if ambient_c is not None and not (math.isfinite(ambient_c) and abs(ambient_c) <= 60):
        raise ValueError(f"--ambient-c {ambient_c:g}: must be a number in [-60, 60] °C")
    fit = PublishedFit.of(fit)
    minutes = segment_minutes(fit.model)
    reg = trace_regressors(trace, ambient_c=ambient_c, hvac_on=hvac_on, segment_minutes=[minutes or 2])
    trip = reg.trip
    for col in ("mean_ambient_c", "hvac_share"):
        if trip[col].isna().any():
            raise ValueError(
                f"trace {trace}: {col} of the trip is undefined (no ambient_c/hvac_on value in it)"
            )
    return predict_trip_rows(
        fit,
        trip,
        reg.segments if minutes else None,
        levels=levels,
        inputs={
            "trace": str(trace) if not isinstance(trace, pd.DataFrame) else "frame",
            "rows_1hz": reg.n_rows,
        }
        | _trip_inputs(trip.iloc[0], fit.model),
        warnings=reg.warnings,
    )
