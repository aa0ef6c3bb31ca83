"""Content fingerprints of fit keys, so the asset refits only what new data touches.

A fit key is (model, year, vehicle_id); year None = all years, vehicle None = fleet. Its fingerprint is a
SHA-256 over everything that determines the fit's result: the model definition, ``MODELS_VERSION`` and
the source of ``pipelines/models`` (:func:`models_code_digest`), the screening rules, the rows that go
in (regressors, energy and the quality evidence, sorted by key), and the analyst decisions that
concern those trips. A new day of 2014 changes the 2014 and all-years fingerprints and leaves 2013's
alone. The repository's version is deliberately not part of it: an unrelated commit would otherwise
refit everything; an edit of the model code itself does refit everything.

:func:`content_fingerprint` is the part without the key: two keys with the same content (one
vehicle's fit and the fleet's, when the fleet is that one vehicle) are one fit computed once.
"""

from __future__ import annotations

import hashlib
from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd

from pipelines.models.screening import EVIDENCE_COLUMNS
from pipelines.models.terms import MODEL_TERMS, TRIP_RAW_COLUMNS, is_micro, term_column

# Bump when a change in pipelines/models changes any published number for unchanged inputs.
# 2: fits.input_ranges_json also holds the raw trip (and segment) inputs' ranges.
# 3: fits.var_model_json, the variance model of a trip's error the prediction intervals use.
# 4: the extended model (model = extended) beside the paper's five, which are unchanged.
# 5: the extended model's second heating hinge below 5 °C (`heating_cold`); the paper's five unchanged.
MODELS_VERSION = "5"


def _column_bytes(values: pd.Series) -> bytes:
    """One column as canonical bytes: its kind, its nulls, then its values in a fixed binary form.

    Numbers by value whatever their type (int32, Int64 and a whole float alike; other floats as
    little-endian float64), anything else as its text. Binary, not text: as CSV the two-year
    default's fingerprints took 2 s a scope, nearly all in formatting numbers.
    """
    dtype = values.dtype
    missing = values.isna().to_numpy()
    if pd.api.types.is_bool_dtype(dtype) or pd.api.types.is_integer_dtype(dtype):
        kind, body = b"i", values.to_numpy("<i8", na_value=0).tobytes()
    elif pd.api.types.is_float_dtype(dtype):
        floats = np.where(missing, 0.0, values.to_numpy("<f8", na_value=0.0)).astype("<f8")
        whole = np.all((floats == np.round(floats)) & (np.abs(floats) < 2.0**53))
        # A count read as float (4.0) is the count (4): the same value in another type does not refit.
        kind, body = (b"i", floats.astype("<i8").tobytes()) if whole else (b"f", floats.tobytes())
    else:  # text, length-prefixed so that no value's content can shift a boundary
        texts = [t.encode() for t in values.astype(str).where(~missing, "").tolist()]
        kind, body = b"s", np.array([len(t) for t in texts], "<i8").tobytes() + b"".join(texts)
    return b"%s|%d|" % (kind, len(values)) + np.packbits(missing).tobytes() + body


def _canonical(frame: pd.DataFrame, columns: list[str], sort: list[str]) -> bytes:
    cols = [c for c in columns if c in frame.columns]
    body = frame[cols].sort_values(sort, kind="stable")
    return b"".join(c.encode() + b"\0" + _column_bytes(body[c]) + b"\0" for c in cols)


@cache
def models_code_digest() -> str:
    """SHA-256 of the model code's source files (``pipelines/models/*.py``), read once per process.

    Beside ``MODELS_VERSION``, which a change of the math must bump: an edit forgotten there still
    refits, rather than reusing a fit the new code would not have produced.
    """
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()


def content_fingerprint(
    model: str, rows: pd.DataFrame, trips: pd.DataFrame, decisions: pd.DataFrame, rules_json: str
) -> str:
    """Fingerprint of what one fit reads, whatever its key (see :func:`fit_fingerprint`)."""
    h = hashlib.sha256()
    h.update(f"{MODELS_VERSION}|{models_code_digest()}|{model}|{','.join(MODEL_TERMS[model])}|".encode())
    h.update(rules_json.encode())
    value_cols = ["trip_id", "energy_kwh"]
    value_cols += [term_column(model, t) for t in MODEL_TERMS[model][1:]]
    # The raw inputs' ranges are published too, so a change in e.g. ambient with the climate off (no
    # term moves) must still refit. Micro rows carry their trip's as ``trip.<column>`` (terms.units).
    value_cols += [c for c in TRIP_RAW_COLUMNS if c not in value_cols]
    sort = ["trip_id"]
    if is_micro(model):
        value_cols += [f"trip.{c}" for c in TRIP_RAW_COLUMNS]
        value_cols += ["segment_minutes", "segment_index"]
        sort = ["trip_id", "segment_index"]
    h.update(_canonical(rows, value_cols, sort))
    trip_ids = set(rows["trip_id"])
    t = trips[trips["trip_id"].isin(trip_ids)]
    h.update(_canonical(t, ["trip_id", *EVIDENCE_COLUMNS], ["trip_id"]))
    d = decisions[decisions["trip_id"].isin(trip_ids)] if len(decisions) else decisions
    if len(d):  # no decision about these trips must hash the same as no decisions file
        h.update(_canonical(d.astype(str), list(d.columns), ["trip_id"]))
    return h.hexdigest()


def keyed_fingerprint(content: str, year: int | None, vehicle_id: str | None) -> str:
    """A key's fingerprint from its :func:`content_fingerprint`."""
    return hashlib.sha256(f"{year}|{vehicle_id}|{content}".encode()).hexdigest()


def fit_fingerprint(
    model: str,
    year: int | None,
    vehicle_id: str | None,
    rows: pd.DataFrame,
    trips: pd.DataFrame,
    decisions: pd.DataFrame,
    rules_json: str,
) -> str:
    """Fingerprint of one fit key.

    Args:
        rows: the rows fitted (trips, or segments of the model's duration), before screening.
        trips: those rows' trips (their evidence columns decide screening).
        decisions: analyst decisions (only those about these trips count).
        rules_json: :func:`pipelines.models.screening.rules_json`.
    """
    content = content_fingerprint(model, rows, trips, decisions, rules_json)
    return keyed_fingerprint(content, year, vehicle_id)
