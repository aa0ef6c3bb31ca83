"""Dagster resources: where the landing zone, the lake and the warehouse are.

Configured from environment variables (``pipelines.settings``) at definition load, or explicitly by
``ev-energy run``, so the UI, the daemon and the command line run the same assets on the same paths.
Every path below a root comes from ``pipelines.layout``.
"""

from __future__ import annotations

from pathlib import Path

import dagster as dg

from pipelines import settings
from pipelines.layout import HomeLayout, LandingLayout
from pipelines.objectstore import ObjectPath
from pipelines.warehouse import Warehouse


class LandingZone(dg.ConfigurableResource):
    """The raw uploads: one folder per vehicle, ``<root>/<vehicle_id>/``. Never written to."""

    root: str

    @property
    def path(self) -> Path:
        return Path(self.root)

    @property
    def layout(self) -> LandingLayout:
        return LandingLayout(self.path)

    def vehicle_dir(self, vehicle_id: str) -> Path:
        return self.layout.vehicle_dir(vehicle_id)

    def vehicle_ids(self) -> list[str]:
        """Vehicle folders with a valid id; other entries are ignored."""
        return self.layout.vehicle_ids()


class Home(dg.ConfigurableResource):
    """Everything the pipeline writes, under ``<home>``: the lake, its state, the warehouse, published files."""

    home: str

    @property
    def layout(self) -> HomeLayout:
        return HomeLayout(settings.home_location(self.home))

    @property
    def lake_root(self) -> Path | ObjectPath:
        return self.layout.lake.root

    def warehouse(self) -> Warehouse:
        """The warehouse of this HOME (a private build database, published atomically)."""
        return Warehouse(self.layout.root)


def build_resources(
    landing: Path | None = None, home: Path | ObjectPath | None = None
) -> dict[str, dg.ConfigurableResource]:
    """The resources of the code location, from arguments or else the environment."""
    landing_root = str((landing or settings.landing_dir()).resolve())
    home_root = str(settings.home_location(home) if home else settings.home_dir())
    return {"landing": LandingZone(root=landing_root), "home": Home(home=home_root)}
