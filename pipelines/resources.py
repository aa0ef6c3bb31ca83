"""Dagster resources: where the landing zone, the lake and the warehouse are.

Configured from environment variables (``pipelines.settings``) at definition load, or explicitly
by the CLI, so the UI, the daemon and ``ev-energy run`` run the same assets on the same paths.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import dagster as dg

from pipelines import settings

if TYPE_CHECKING:
    from pipelines.warehouse import Warehouse

VEHICLE_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class LandingZone(dg.ConfigurableResource):
    """The raw uploads: one folder per vehicle, ``<root>/<vehicle_id>/``. Never written to."""

    root: str

    @property
    def path(self) -> Path:
        return Path(self.root)

    def vehicle_dir(self, vehicle_id: str) -> Path:
        return self.path / vehicle_id

    def vehicle_ids(self) -> list[str]:
        """Vehicle folders with a valid id; other entries are ignored (and reported by the sensor)."""
        if not self.path.is_dir():
            return []
        return sorted(p.name for p in self.path.iterdir() if p.is_dir() and VEHICLE_ID.match(p.name))


class Lake(dg.ConfigurableResource):
    """The Parquet lake under ``<home>/lake``: telemetry, ingest reports, quarantine."""

    home: str

    @property
    def root(self) -> Path:
        return Path(self.home) / "lake"

    @property
    def state_dir(self) -> Path:
        """Private bookkeeping (file index of the landing zone, fit fingerprints)."""
        return Path(self.home) / ".state"


class WarehouseResource(dg.ConfigurableResource):
    """The DuckDB warehouse: a private build database, published atomically to ``<home>/warehouse.duckdb``."""

    home: str

    def get(self) -> Warehouse:
        from pipelines.warehouse import Warehouse

        return Warehouse(Path(self.home))

    @property
    def published_dir(self) -> Path:
        return Path(self.home) / "published"


def build_resources(
    landing: Path | None = None, home: Path | None = None
) -> dict[str, dg.ConfigurableResource]:
    """The resources of the code location, from arguments or else the environment."""
    landing_root = str((landing or settings.landing_dir()).resolve())
    home_root = str((home or settings.home_dir()).resolve())
    return {
        "landing": LandingZone(root=landing_root),
        "lake": Lake(home=home_root),
        "warehouse": WarehouseResource(home=home_root),
    }
