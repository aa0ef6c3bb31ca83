"""The vehicles of a landing zone as the later stages need them: time zone, mass and profile, from one place.

Each vehicle's ``vehicle.toml`` (``pipelines.ingest.config``) may name its time zone, model and mass; a
vehicle that names no mass weighs what its profile says (``profiles.py``: the model's car as driven),
and a vehicle of no known model what the paper's Leaf weighed as driven, so the physics check of the
coefficients and the report's physics table use the same mass for the same vehicle.

Ingest imports ``pipelines.vehicles.profiles`` (the bounds); this package imports only the ingest's
``config`` module, which never imports the profiles, so neither import order makes a circle.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd

from pipelines.ingest.config import VehicleConfig, read_vehicle_config
from pipelines.ingest.errors import IngestError
from pipelines.layout import LandingLayout
from pipelines.vehicles.profiles import (
    PAPER_MASS_KG,
    PROFILES,
    UNKNOWN,
    VehicleProfile,
    profile_for_model,
    recognise,
    resolve,
)

__all__ = [
    "PAPER_MASS_KG",
    "PROFILES",
    "UNKNOWN",
    "VehicleProfile",
    "mass_of",
    "masses",
    "profile_for_model",
    "recognise",
    "resolve",
    "timezones",
    "vehicle_configs",
]


def vehicle_configs(landing_root: Path, vehicle_ids: Iterable[str] | None = None) -> dict[str, VehicleConfig]:
    """``vehicle.toml`` of each vehicle (every readable vehicle folder when ``vehicle_ids`` is None)."""
    landing = LandingLayout(Path(landing_root))
    if vehicle_ids is not None:
        return {v: read_vehicle_config(landing.vehicle_dir(v)) for v in sorted(vehicle_ids)}
    out = {}
    for v in landing.vehicle_ids():
        try:
            out[v] = read_vehicle_config(landing.vehicle_dir(v))
        except IngestError:  # refused at ingest (pipelines.landing.days_with_data): it has no data here
            continue
    return out


def timezones(landing_root: Path, vehicle_ids: Iterable[str]) -> dict[str, str]:
    """Each vehicle's IANA time zone: its local days are days there."""
    return {v: c.timezone for v, c in vehicle_configs(landing_root, vehicle_ids).items()}


def masses(landing_root: Path) -> dict[str, float]:
    """Every vehicle's mass in kg: its own ``mass_kg``, else its model's profile, else :data:`PAPER_MASS_KG`."""
    return {v: c.mass_kg or _profile_mass(c.model) for v, c in vehicle_configs(landing_root).items()}


def _profile_mass(model: str | None) -> float:
    profile = profile_for_model(model)
    return PAPER_MASS_KG if profile is None else profile.mass_kg


def mass_of(masses_kg: Mapping[str, float] | float, vehicle_id: str | None) -> float:
    """The mass a fit of ``vehicle_id`` stands for; a fleet fit (``None``) weighs the fleet's mean.

    A vehicle not in ``masses_kg`` (a fit of a vehicle whose folder is gone) is the paper's vehicle.
    """
    if not isinstance(masses_kg, Mapping):
        return float(masses_kg)
    if vehicle_id is None or pd.isna(vehicle_id):  # the fleet (None in Python, NULL in the tables)
        return float(sum(masses_kg.values()) / len(masses_kg)) if masses_kg else PAPER_MASS_KG
    return float(masses_kg.get(vehicle_id, PAPER_MASS_KG))
