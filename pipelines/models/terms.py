"""Model definitions (De Cauwer et al. 2015, Eqs. 3, 7 and 8) and their design matrices.

A *model* is a list of regressor terms plus an intercept. Macro and hybrid are fitted on trips; the micro
models on segments of 2, 5 or 10 minutes, whose predictions are summed back to trips. Every function here
takes the ``trips``/``segments`` columns of ``docs/contracts.md`` (pandas or polars) and returns pandas.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pandas as pd

# A fit's key in every model table: year NULL = all years, vehicle_id NULL = fleet-pooled.
FIT_KEY: tuple[str, ...] = ("model", "year", "vehicle_id")
# The paper's five, then ours (docs/models.md, "The extended model"): the paper's five never change.
PAPER_MODELS: tuple[str, ...] = ("macro", "hybrid", "micro_2min", "micro_5min", "micro_10min")
MODELS: tuple[str, ...] = (*PAPER_MODELS, "extended")
# The extended model's terms beyond the constant, in the order they were added to the hybrid's when the
# evidence of docs/models.md was measured (each kept because it lowered leak-free error there).
EXTENDED_TERMS: tuple[str, ...] = (
    "constant",
    "distance",
    "kinetic",
    "aero",
    "duration",
    "warmup_heat",
    "warmup_cool",
    "regen_cap",
    "heating",
    "heating_cold",
    "cooling",
    "net_elevation",
    "hilliness",
)

# Regressor terms per model, in the order the paper's tables list them (the intercept comes first).
MODEL_TERMS: dict[str, tuple[str, ...]] = {
    "macro": ("constant", "distance", "aero", "aux", "climb", "descent"),
    "hybrid": ("constant", "distance", "kinetic", "aero", "aux", "climb", "descent"),
    **{
        f"micro_{m}min": (
            "constant",
            "distance",
            "kinetic_pos",
            "kinetic_neg",
            "aero",
            "aux",
            "climb",
            "descent",
        )
        for m in (2, 5, 10)
    },
    "extended": EXTENDED_TERMS,
}
# The extended model's terms a fit keeps only where they lower its leave-one-out error
# (``fit.unhelpful_terms``): all but the hybrid's and the net elevation.
EXTENDED_OPTIONAL: tuple[str, ...] = tuple(
    t for t in EXTENDED_TERMS if t not in (*MODEL_TERMS["hybrid"], "net_elevation")
)
# Every term of every model, the paper's first; ``warmup`` (the form of the warm-up) is scored
# by the term evidence (pipelines.models.evidence) though no published model has it.
TERMS: tuple[str, ...] = (*dict.fromkeys(t for terms in MODEL_TERMS.values() for t in terms), "warmup")

# Source column of each term. Macro's aerodynamic term is <v>²·Δs (Eq. 3); everywhere else Σv²Δs (Eq. 4).
_COLUMNS: dict[str, str] = {
    "distance": "distance_km",
    "aero": "aero",
    "aux": "aux",
    "kinetic": "kinetic",
    "kinetic_pos": "kinetic_pos",
    "kinetic_neg": "kinetic_neg",
    "climb": "climb_m",
    "descent": "descent_m",
    "duration": "duration_h",
    "warmup": "warmup",
    "warmup_heat": "warmup_heat",
    "warmup_cool": "warmup_cool",
    "regen_cap": "regen_cap",
    "heating": "heating",
    "heating_cold": "heating_cold",
    "cooling": "cooling",
    "net_elevation": "net_elevation_m",
    "hilliness": "hilliness_m",
}

TERM_LABELS: dict[str, str] = {
    "constant": "Constant",
    "distance": "Rolling resistance",
    "kinetic": "Acceleration",
    "kinetic_pos": "Acceleration (pos)",
    "kinetic_neg": "Acceleration (neg)",
    "aero": "Aerodynamic",
    "aux": "Auxiliaries",
    "climb": "Pos. elevation",
    "descent": "Neg. elevation",
    "duration": "Duration (base load)",
    "warmup": "Warm-up after parking",
    "warmup_heat": "Heating warm-up",
    "warmup_cool": "Cooling pull-down",
    "regen_cap": "Regen capped",
    "heating": "Heating",
    "heating_cold": "Heating below 5 °C",
    "cooling": "Cooling",
    "net_elevation": "Net elevation",
    "hilliness": "Hilliness",
}


# The heating hinge's second knot, °C. A heater's draw is not linear in the degrees all the way down: a
# PTC heater reaches its power limit in frost (the cabin then warms slower, the energy stops growing
# with the cold), a heat pump's COP falls (it grows faster). Either way the slope changes; where, the
# data cannot tell finely, so one round knot in the cold: 5 °C, the lower edge of the report's
# temperature bands. Its sign is free; the forward selection keeps it only where it lowers the
# leave-one-out error (docs/models.md: on the two-year default it brought the year-back 99 % coverage
# of trips above 5 kWh from 0.964 to 1.0, the 2014 fit no longer over-predicting cold March 2013).
COLD_KNOT_C = 5.0


def heating_cold_term(frame: pd.DataFrame) -> np.ndarray:
    """max(:data:`COLD_KNOT_C` − T, 0)·hvac_share·Δt per row, °C·h: NaN where an input is missing.

    Derived here from three ``trips`` columns the SQL computes (``mean_ambient_c``, ``hvac_share``,
    ``duration_h``) rather than stored: a warehouse built before it needs no rebuild, and a planned
    trip (``ev-energy predict``) gets it from the same columns.
    """

    def col(name: str) -> np.ndarray:
        if name not in frame.columns:
            return np.full(len(frame), np.nan)
        return pd.to_numeric(frame[name], errors="coerce").to_numpy(float)

    ambient, hvac, hours = col("mean_ambient_c"), col("hvac_share"), col("duration_h")
    return np.maximum(COLD_KNOT_C - ambient, 0.0) * hvac * hours


# Term columns computed from other columns when a frame lacks them (:func:`with_term_columns`,
# :func:`design_matrix`).
_DERIVED = {"heating_cold": heating_cold_term}


@contextmanager
def variant_model(name: str, terms: tuple[str, ...]) -> Iterator[str]:
    """Register a model of ``terms`` under ``name`` for the duration of the block (evidence runs).

    The term-evidence table of docs/models.md (:mod:`pipelines.models.evidence`) scores variants of the
    extended model through the same fit, screening and validation code as the published models; they
    are never published, so the registry is restored on exit.
    """
    if name in MODEL_TERMS:
        raise ValueError(f"model {name!r} exists already")
    unknown = [t for t in terms if t not in TERMS]
    if unknown or not terms or terms[0] != "constant":
        raise ValueError(f"variant {name!r}: terms must start with constant and be known, got {terms}")
    MODEL_TERMS[name] = tuple(terms)
    try:
        yield name
    finally:
        del MODEL_TERMS[name]


# Raw trip inputs whose fitted range is published beside the terms' (``fits.input_ranges_json``). The
# models see temperature only through aux and duration only through aero/aux, so a -25 °C trip with the
# climate off, or a 2-minute one, is outside what the fit saw without any term showing it.
RAW_INPUTS: tuple[str, ...] = ("distance_km", "duration_h", "mean_speed_kmh", "mean_ambient_c", "hvac_share")
# Inputs of the variance model of a trip's error (``fit.trip_error_variance``): "constant" is 1 per
# trip, the others are the trip's totals (a micro trip's: the sums over its segments).
VARIANCE_INPUTS: tuple[str, ...] = ("constant", "distance_km", "duration_h", "aux")
# The extended model's: also its two largest error sources beyond the paper's, a capped regeneration
# (the share of braking the friction brakes take varies trip to trip) and the warm-up transient. With
# the paper's four only, year-ahead 99 % coverage of its 2.5-5 kWh trips was 0.958 on the default data.
EXTENDED_VARIANCE_INPUTS: tuple[str, ...] = (*VARIANCE_INPUTS, "regen_cap", "warmup_heat", "warmup_cool")
# Trip columns attached to a micro model's segment rows (mean speed is derived from distance/duration).
TRIP_RAW_COLUMNS: tuple[str, ...] = ("distance_km", "duration_h", "mean_ambient_c", "hvac_share")


def term_column(model: str, term: str) -> str:
    """Return the `trips`/`segments` column a model's term is read from."""
    if term == "aero" and model == "macro":
        return "aero_macro"
    return _COLUMNS[term]


def segment_minutes(model: str) -> int | None:
    """Segment duration of a micro model in minutes, or None for trip-level models."""
    if model.startswith("micro_"):
        return int(model.removeprefix("micro_").removesuffix("min"))
    return None


def is_micro(model: str) -> bool:
    """True for the segment-level models."""
    return segment_minutes(model) is not None


def to_pandas(frame: Any, copy: bool = True) -> pd.DataFrame:
    """Accept a pandas or polars DataFrame and return pandas (a copy, never a view of the caller's;
    ``copy=False``: a pandas frame as it is, for a caller that only reads it)."""
    if isinstance(frame, pd.DataFrame):
        return frame.copy() if copy else frame
    if hasattr(frame, "to_pandas"):
        return frame.to_pandas()
    return pd.DataFrame(frame)


def with_year(trips: Any) -> pd.DataFrame:
    """Trips as pandas with an integer ``year`` taken from ``date`` (the local day the trip starts on)."""
    out = to_pandas(trips)
    if "year" not in out.columns:
        out["year"] = pd.to_datetime(out["date"]).dt.year.astype("int64")
    return out


def with_term_columns(trips: pd.DataFrame) -> pd.DataFrame:
    """``trips`` with every trip-level term column of :data:`MODELS` present (NaN where it was absent).

    A warehouse built before the extended model's inputs (``models_version`` < 4) lacks them until its
    trips are rebuilt: the extended fit then has no complete row and is ``not_estimable`` (its ``why``
    counts the rows left out), while the paper's five fit as before.
    """
    missing = {
        c: _DERIVED[c](trips) if c in _DERIVED else np.nan
        for m in MODELS
        if not is_micro(m)
        for t in MODEL_TERMS[m][1:]
        if (c := term_column(m, t)) not in trips.columns
    }
    return trips.assign(**missing) if missing else trips


def units(model: str, trips: pd.DataFrame, segments: pd.DataFrame | None) -> pd.DataFrame:
    """Rows a model is fitted on: trips for macro/hybrid, that model's segments for micro models.

    Segments get the trip's ``year`` and ``vehicle_id`` (a trip crossing midnight on New Year's Eve
    belongs to the year it starts in), and only segments of trips present in ``trips`` are kept. They
    also carry the trip's raw inputs as ``trip.<column>`` (:data:`TRIP_RAW_COLUMNS` present in
    ``trips``), so per-trip input ranges can be published and checked from the fitted rows alone.
    """
    minutes = segment_minutes(model)
    if minutes is None:
        return trips
    if segments is None or len(segments) == 0:
        return pd.DataFrame(columns=[*segments.columns] if segments is not None else ["trip_id"])
    seg = segments[segments["segment_minutes"] == minutes]
    raw = [c for c in TRIP_RAW_COLUMNS if c in trips.columns]
    keep = trips[["trip_id", "year", *raw]].rename(columns={c: f"trip.{c}" for c in raw})
    drop = [c for c in ("year", *keep.columns[2:]) if c in seg.columns]
    seg = seg.drop(columns=drop).merge(keep, on="trip_id")
    return seg.sort_values(["trip_id", "segment_index"], kind="stable").reset_index(drop=True)


def segment_inputs(columns: Iterable[str]) -> list[str]:
    """Those of ``columns`` (a ``segments`` table's, in its order) that a micro model reads: the
    ids and order of its rows, its response and terms, the raw inputs whose ranges are published
    (:data:`TRIP_RAW_COLUMNS`), the variance inputs, ``date`` (the calibration's folds are blocked by
    its week) and ``vehicle_id``. The others (time stamps, sample counts, the CMF, the energy split)
    no fit, screening, prediction or fingerprint reads: the model stage reads and sends none of them.
    """
    reads = {"trip_id", "vehicle_id", "date", "segment_minutes", "segment_index", "energy_kwh"}
    reads |= {term_column(m, t) for m in MODEL_TERMS if is_micro(m) for t in MODEL_TERMS[m][1:]}
    reads |= {*TRIP_RAW_COLUMNS, *VARIANCE_INPUTS[1:]}
    return [c for c in columns if c in reads]


def model_segments(model: str, segments: pd.DataFrame | None) -> pd.DataFrame | None:
    """The part of ``segments`` that :func:`units` (so a fit, a prediction) reads for ``model``: none
    for a trip-level model, that duration's rows and :func:`segment_inputs` for a micro model. What a
    worker is sent: a third of the segments, or nothing. When no segment has that duration all rows
    are kept, so :func:`units` takes the same path (and gives the same empty frame) as with the whole
    table."""
    minutes = segment_minutes(model)
    if minutes is None or segments is None:
        return None
    own = segments["segment_minutes"] == minutes
    return segments.loc[own if own.any() else slice(None), segment_inputs(segments.columns)]


def design_matrix(model: str, frame: pd.DataFrame) -> pd.DataFrame:
    """Design matrix of a model: one column per term (``constant`` = 1), float64, NaN where missing."""
    cols: dict[str, np.ndarray] = {"constant": np.ones(len(frame))}
    for term in MODEL_TERMS[model][1:]:
        column = term_column(model, term)
        if column not in frame.columns and column in _DERIVED:
            cols[term] = _DERIVED[column](frame)
            continue
        cols[term] = pd.to_numeric(frame[column], errors="coerce").to_numpy(float)
    return pd.DataFrame(cols, index=frame.index)


def _raw_values(frame: pd.DataFrame, prefix: str = "") -> dict[str, np.ndarray]:
    """:data:`RAW_INPUTS` of ``frame`` (columns ``prefix + name``) as float arrays; absent ones left out.

    Mean speed is distance / driving time (``driving_h``; duration where a frame has none, as segments),
    the formula of ``sql/trips.sql``.
    """

    def col(name: str) -> np.ndarray | None:
        c = prefix + name
        return pd.to_numeric(frame[c], errors="coerce").to_numpy(float) if c in frame.columns else None

    out = {name: v for name in RAW_INPUTS if name != "mean_speed_kmh" and (v := col(name)) is not None}
    driving = col("driving_h")
    if driving is None:
        driving = out.get("duration_h")
    if "distance_km" in out and driving is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = out["distance_km"] / driving
        out["mean_speed_kmh"] = np.where(np.isfinite(speed), speed, np.nan)
    return {name: out[name] for name in RAW_INPUTS if name in out}


def range_inputs(model: str, rows: pd.DataFrame) -> pd.DataFrame:
    """Every value whose fitted range ``fits.input_ranges_json`` publishes, one row per fitted unit.

    ``rows`` are the model's units (:func:`units`: trips, or segments carrying ``trip.*`` columns).
    Columns: the model's terms (no constant; per segment for micro models), ``trip.<input>`` for the
    :data:`RAW_INPUTS` of the trip, and for micro models ``segment.<input>`` of the segment. NaN where
    a column is missing or NULL (never outside a range).
    """
    x = design_matrix(model, rows).drop(columns="constant")
    cols: dict[str, np.ndarray] = {t: x[t].to_numpy(float) for t in x.columns}
    if is_micro(model):
        cols |= {f"segment.{k}": v for k, v in _raw_values(rows).items()}
        cols |= {f"trip.{k}": v for k, v in _raw_values(rows, "trip.").items()}
    else:
        cols |= {f"trip.{k}": v for k, v in _raw_values(rows).items()}
    return pd.DataFrame(cols, index=rows.index)


def trip_design(
    model: str, trips: pd.DataFrame, segments: pd.DataFrame | None, *, rows: pd.DataFrame | None = None
) -> pd.DataFrame:
    """Per-trip design rows: the trip's own row, or for micro models the sum of its segments' rows.

    The sum of segment rows (the constant column then counts the segments) times the coefficients is the
    sum of the segment predictions, which is how the paper predicts a trip with the micro model. The
    result is indexed by ``trip_id`` and carries ``n_segments`` (1 for trip-level models). ``rows``:
    :func:`units` of these trips when the caller has them already.
    """
    if not is_micro(model):
        x = design_matrix(model, trips)
        x.index = trips["trip_id"].to_numpy()
        x["n_segments"] = 1
        return x
    seg = units(model, trips, segments) if rows is None else rows
    x = design_matrix(model, seg)
    x["trip_id"] = seg["trip_id"].to_numpy()
    grouped = x.groupby("trip_id", sort=False)
    summed = grouped.sum()
    summed["n_segments"] = grouped.size()
    return summed


def variance_names(model: str) -> tuple[str, ...]:
    """Inputs of a model's variance model: :data:`VARIANCE_INPUTS`, more for the extended model."""
    return EXTENDED_VARIANCE_INPUTS if model == "extended" else VARIANCE_INPUTS


def variance_inputs(rows: pd.DataFrame, names: tuple[str, ...] = VARIANCE_INPUTS) -> pd.DataFrame:
    """``names`` (:data:`VARIANCE_INPUTS` by default) per trip from a model's units (trips, or
    segments summed per trip).

    Indexed by ``trip_id`` in first-seen order; NaN where a unit lacks an input (a NaN in any of a
    trip's segments makes the trip's total NaN: its variance is then unknown, not smaller).
    """
    cols = {"trip_id": rows["trip_id"].to_numpy()}
    for name in names[1:]:
        v = rows[name] if name in rows.columns else pd.Series(np.nan, index=rows.index)
        cols[name] = pd.to_numeric(v, errors="coerce").to_numpy(float)
    frame = pd.DataFrame(cols)
    cols = list(names[1:])
    out = frame.groupby("trip_id", sort=False)[cols].sum()
    missing = frame[cols].isna().groupby(frame["trip_id"], sort=False).any()
    out = out.mask(missing.reindex(out.index))
    out.insert(0, "constant", 1.0)
    return out[list(names)]


def key_mask(frame: pd.DataFrame, column: str, value: Any) -> pd.Series:
    """Rows whose ``column`` equals ``value``, where None selects NULL (all years, fleet).

    Null-safe: nullable columns compare to NA, which must count as no match, not as an error.
    """
    if value is None:
        return frame[column].isna().astype(bool)
    return frame[column].eq(value).fillna(False).astype(bool)


def fit_key_mask(frame: pd.DataFrame, model: str, year: int | None, vehicle_id: str | None) -> pd.Series:
    """Rows of one fit key (:func:`key_mask` on ``model``, ``year`` and ``vehicle_id``; None = NULL)."""
    return (
        key_mask(frame, "model", model)
        & key_mask(frame, "year", year)
        & key_mask(frame, "vehicle_id", vehicle_id)
    )
