"""The trip (and segment) rows a prediction reads, assembled from macro arguments or from a trace.

Nothing here computes a regressor by its own formula: the macro inputs' derived columns are evaluated
by DuckDB with the macros of ``sql/regressors.sql`` (the ones ``sql/trips.sql`` calls), and a trace goes
through the warehouse SQL itself (:mod:`pipelines.predict.trace`). What is added is the checking of
what the user typed, with the flag to blame, and the record of what the regressors came from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import duckdb
import numpy as np
import pandas as pd

from pipelines.models.terms import is_micro, segment_minutes
from pipelines.predict.trace import trace_regressors
from pipelines.warehouse.runner import install_macros, run_sql

__all__ = [
    "EXTENDED_INPUTS",
    "MACRO_ARGS",
    "MACRO_FLAGS",
    "MAX_MEAN_SPEED_KMH",
    "TripInputs",
    "comfort_c",
    "extended_needs",
    "extended_trip",
    "macro_inputs",
    "macro_trips",
    "planned_regressors",
    "trace_inputs",
    "trip_inputs",
    "with_trip_year",
]

MAX_MEAN_SPEED_KMH = 250.0  # above this the inputs are a typo, not a trip

# The macro arguments of ``ev-energy predict`` (and :func:`macro_inputs`), in the order reports show them.
MACRO_ARGS: tuple[str, ...] = (
    "distance_km",
    "duration_min",
    "idle_min",
    "ambient_c",
    "hvac_share",
    "climb_m",
    "descent_m",
)
# The macro inputs' command-line flags, so a warning names what the user typed.
MACRO_FLAGS: dict[str, str] = {
    "distance_km": "--distance-km",
    "driving_h": "--duration-min",
    "duration_h": "--duration-min + --idle-min",
    "mean_ambient_c": "--ambient-c",
    "hvac_share": "--hvac-share",
    "climb_m": "--climb-m",
    "descent_m": "--descent-m",
}


@dataclass
class TripInputs:
    """One trip to predict: its ``trips`` row, its segments (micro models), and where it came from.

    ``inputs`` is what the report shows as the inputs; ``flags`` names the command-line flag of a raw
    input in range warnings (macro); ``warnings`` are notes about the inputs themselves.
    """

    trip: pd.DataFrame
    segments: pd.DataFrame | None
    inputs: dict[str, Any]
    flags: dict[str, str] | None = None
    warnings: list[str] = field(default_factory=list)


def with_trip_year(trips: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``trips`` with ``year`` (from ``date``; 0 without one).

    ``units()`` attaches the trip's year to its segments; a planned trip has no year that matters.
    """
    out = trips.copy()
    if "year" not in out.columns:
        out["year"] = pd.to_datetime(out["date"]).dt.year.astype("int64") if "date" in out.columns else 0
    return out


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


def macro_trips(
    distance_km: Any,
    duration_h: Any,
    ambient_c: Any,
    hvac_share: Any,
    climb_m: Any,
    descent_m: Any,
    trip_id: Any = None,
    driving_h: Any = None,
) -> pd.DataFrame:
    """``trips`` rows (macro columns) from the basic inputs, scalars or arrays, checked.

    ``duration_h`` is the whole time the car is on, ``driving_h`` the driving time (first to last moving
    second; default ``duration_h``: no idle before leaving or after arriving), as in ``trips``.

    The derived columns (``mean_speed_kmh``, ``aero_macro``, ``aux``) come from :func:`planned_regressors`:
    the formulas ``sql/trips.sql`` uses, evaluated by DuckDB.
    """
    cols = {
        "distance_km": distance_km,
        "duration_h": duration_h,
        "driving_h": duration_h if driving_h is None else driving_h,
        "mean_ambient_c": ambient_c,
        "hvac_share": hvac_share,
        "climb_m": climb_m,
        "descent_m": descent_m,
    }
    frame = pd.DataFrame({k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in cols.items()})
    for col, flag in MACRO_FLAGS.items():
        v = frame[col].to_numpy()
        checks = {
            "a finite number": ~np.isfinite(v),
            "> 0": (v <= 0) if col in ("distance_km", "duration_h", "driving_h") else np.zeros(len(v), bool),
            ">= 0": (v < 0) if col in ("climb_m", "descent_m") else np.zeros(len(v), bool),
            "in [0, 1]": ((v < 0) | (v > 1)) if col == "hvac_share" else np.zeros(len(v), bool),
            "in [-60, 60] °C": (np.abs(v) > 60) if col == "mean_ambient_c" else np.zeros(len(v), bool),
        }
        for rule, bad in checks.items():
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                shown = v[i] * 60 if col in ("duration_h", "driving_h") else v[i]
                where = f" (row {i})" if len(v) > 1 else ""
                raise ValueError(f"{flag} {shown:g}{where}: must be {rule}")
    if (frame["driving_h"] > frame["duration_h"]).any():
        i = int(np.flatnonzero(frame["driving_h"] > frame["duration_h"])[0])
        raise ValueError(
            f"driving time {frame['driving_h'][i] * 60:g} min is longer than the time on (row {i})"
        )
    # Only to refuse a unit mistake; the published mean speed is the formula's (planned_regressors).
    speed = frame["distance_km"] / frame["driving_h"]
    if (speed > MAX_MEAN_SPEED_KMH).any():
        i = int(np.flatnonzero(speed > MAX_MEAN_SPEED_KMH)[0])
        raise ValueError(
            f"--distance-km {frame['distance_km'][i]:g} in --duration-min {frame['driving_h'][i] * 60:g} is a "
            f"mean speed of {speed[i]:.0f} km/h: check the units (km, minutes)"
        )
    frame = planned_regressors(frame)
    frame.insert(0, "trip_id", [f"planned:{i}" for i in range(len(frame))] if trip_id is None else trip_id)
    return frame


def macro_inputs(model: str, given: Mapping[str, float]) -> TripInputs:
    """The planned trip of the macro arguments (``ev-energy predict`` without a trace), checked.

    ``given``: ``distance_km``, ``duration_min`` (driving), ``ambient_c``, ``hvac_share``, ``climb_m``,
    ``descent_m``, and optionally ``idle_min``: the car on, standing, before leaving and after arriving
    (the climate's time, default 0), which the trips table counts in the trip's duration.
    """
    if model != "macro":
        raise ValueError(
            f"--model {model} needs a trace (--trace FILE); only macro predicts from distance, time, "
            "temperature, climate use, climb and descent"
        )
    given = {"idle_min": 0.0, **{k: v for k, v in given.items() if v is not None}}
    for name, flag in (("duration_min", "--duration-min"), ("idle_min", "--idle-min")):
        value = given[name]
        if not (isinstance(value, int | float) and math.isfinite(value)):
            raise ValueError(f"{flag} {value!r}: must be a finite number")
    if given["idle_min"] < 0:
        raise ValueError(f"--idle-min {given['idle_min']:g}: must be >= 0")
    trip = macro_trips(
        given["distance_km"],
        (given["duration_min"] + given["idle_min"]) / 60.0,
        given["ambient_c"],
        given["hvac_share"],
        given["climb_m"],
        given["descent_m"],
        driving_h=given["duration_min"] / 60.0,
    )
    inputs = {k: float(given[k]) for k in MACRO_ARGS}
    flags = {**MACRO_FLAGS, "mean_speed_kmh": "--distance-km / --duration-min"}
    return TripInputs(trip=trip, segments=None, inputs=inputs, flags=flags)


# What a planned trip needs beyond its trace for the extended model: (argument, flag, what it is).
EXTENDED_INPUTS: tuple[tuple[str, str, str], ...] = (
    ("park_h", "--park-h", "hours the car stood before the trip (key-off to key-on: its warm-up)"),
    ("soc_start_pct", "--soc-start-pct", "state of charge at departure, % (regen availability)"),
)


def extended_needs(given: Mapping[str, Any]) -> None:
    """Refuse an extended-model prediction that lacks an input a trace cannot hold, naming each."""
    # A recorded trip's own regen share (Python API) stands in for the SOC at departure.
    known = {k for k, v in given.items() if v is not None} | (
        {"soc_start_pct"} if given.get("regen_cap_share") is not None else set()
    )
    missing = [f"{flag} ({what})" for name, flag, what in EXTENDED_INPUTS if name not in known]
    if missing:
        raise ValueError(
            "the extended model needs, beside the trace, " + "; ".join(missing) + " (optional: "
            "--net-elevation-m, end minus start elevation from a map, instead of the trace's altitude)"
        )
    checks = (
        ("park_h", "--park-h", lambda v: v >= 0, ">= 0"),
        ("soc_start_pct", "--soc-start-pct", lambda v: 0 <= v <= 100, "in [0, 100]"),
        ("net_elevation_m", "--net-elevation-m", lambda v: abs(v) <= 9000, "in [-9000, 9000] m"),
        ("regen_cap_share", "regen_cap_share", lambda v: 0 <= v <= 1, "in [0, 1]"),
    )
    for name, flag, ok, rule in checks:
        v = given.get(name)
        if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and ok(v)):
            raise ValueError(f"{flag} {v!r}: must be a finite number {rule}")


def extended_trip(trip: pd.DataFrame, given: Mapping[str, Any]) -> pd.DataFrame:
    """The trace's trip row with the extended model's inputs from ``given`` (``sql/planned_extended.sql``)."""
    con = _formulas()
    try:
        con.register("planned", trip)
        names = ("park_h", "soc_start_pct", "net_elevation_m", "regen_cap_share")
        params = {k: given.get(k) for k in names}
        return run_sql(con, "planned_extended", params).df()
    finally:
        con.close()


def trace_inputs(
    model: str,
    trace: Path | str | pd.DataFrame,
    *,
    ambient_c: float | None = None,
    hvac_share: float | None = None,
    extended: Mapping[str, Any] | None = None,
) -> TripInputs:
    """The trip (and, for a micro ``model``, its segments) of a trace, by the warehouse SQL.

    ``ambient_c`` and ``hvac_share`` (0 or 1: HVAC off or on for the whole trace) stand in for trace
    columns that are absent. ``extended``: the extended model's ``park_h``, ``soc_start_pct`` and
    optional ``net_elevation_m`` (:data:`EXTENDED_INPUTS`), refused when one is missing.
    """
    if model == "extended":
        extended_needs(extended or {})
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
    minutes = segment_minutes(model)
    # trace_regressors always runs sql/segments.sql; a trip model's segments are built but not used.
    reg = trace_regressors(trace, ambient_c=ambient_c, hvac_on=hvac_on, segment_minutes=[minutes or 2])
    trip = reg.trip
    if model == "extended":
        trip = extended_trip(trip, extended or {})
    for col in ("mean_ambient_c", "hvac_share"):
        if trip[col].isna().any():
            raise ValueError(
                f"trace {trace}: {col} of the trip is undefined (no ambient_c/hvac_on value in it)"
            )
    inputs = {
        "trace": str(trace) if not isinstance(trace, pd.DataFrame) else "frame",
        "rows_1hz": reg.n_rows,
    } | trip_inputs(trip.iloc[0], model)
    segments = reg.segments if minutes else None
    return TripInputs(trip=trip, segments=segments, inputs=inputs, warnings=reg.warnings)


def trip_inputs(t: pd.Series, model: str) -> dict[str, Any]:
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
    if model == "extended":
        keys += ["kinetic", "park_h", "soc_start_pct", "regen_cap_share", "net_elevation_m", "hilliness_m"]
    out = {}
    for k in keys:
        if k in t and not pd.isna(t[k]):
            out[k] = float(t[k])
    return out
