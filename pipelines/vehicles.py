"""The vehicles of a landing zone as the later stages need them: time zone and mass, from one place.

Each vehicle's ``vehicle.toml`` (``pipelines.ingest.config``) may name its time zone and mass; a vehicle
that names no mass is taken to weigh what the paper's Leaf weighed as driven, so the physics check of
the coefficients and the report's physics table use the same mass for the same vehicle.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import pandas as pd

from pipelines.ingest import VehicleConfig, read_vehicle_config
from pipelines.layout import LandingLayout

# The paper's 2012 Nissan Leaf as driven (kerb weight plus driver and logger; docs/models.md).
PAPER_MASS_KG = 1700.0


def vehicle_configs(landing_root: Path, vehicle_ids: Iterable[str] | None = None) -> dict[str, VehicleConfig]:
    """``vehicle.toml`` of each vehicle (every vehicle folder when ``vehicle_ids`` is None)."""
    landing = LandingLayout(Path(landing_root))
    ids = landing.vehicle_ids() if vehicle_ids is None else sorted(vehicle_ids)
    return {v: read_vehicle_config(landing.vehicle_dir(v)) for v in ids}


def timezones(landing_root: Path, vehicle_ids: Iterable[str]) -> dict[str, str]:
    """Each vehicle's IANA time zone: its local days are days there."""
    return {v: c.timezone for v, c in vehicle_configs(landing_root, vehicle_ids).items()}


def masses(landing_root: Path) -> dict[str, float]:
    """Every vehicle's mass in kg: its own ``mass_kg``, else :data:`PAPER_MASS_KG`."""
    return {v: c.mass_kg or PAPER_MASS_KG for v, c in vehicle_configs(landing_root).items()}


def mass_of(masses_kg: Mapping[str, float] | float, vehicle_id: str | None) -> float:
    """The mass a fit of ``vehicle_id`` stands for; a fleet fit (``None``) weighs the fleet's mean.

    A vehicle not in ``masses_kg`` (a fit of a vehicle whose folder is gone) is the paper's vehicle.
    """
    if not isinstance(masses_kg, Mapping):
        return float(masses_kg)
    if vehicle_id is None or pd.isna(vehicle_id):  # the fleet (None in Python, NULL in the tables)
        return float(sum(masses_kg.values()) / len(masses_kg)) if masses_kg else PAPER_MASS_KG
    return float(masses_kg.get(vehicle_id, PAPER_MASS_KG))
