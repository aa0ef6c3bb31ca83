"""Ingest: raw logger dumps of every supported format to validated 1 Hz telemetry.

Public API (wired into Dagster by the pipeline):

- :func:`read_vehicle_config` — ``vehicle.toml`` of a landing folder (:class:`VehicleConfig`).
- :func:`discover_days` — local days that hold data; :func:`build_index` — the cached file index
  (:class:`FileEntry` per file); :func:`local_days`, :func:`day_bounds_us` — days in a vehicle's zone.
- :func:`build_telemetry_day` — one vehicle-day as a ``telemetry_1hz`` table, report and issues
  (:class:`IngestResult`; :class:`IngestIssue`, :class:`IngestError`).
- :func:`write_partition` — atomic Parquet partition + ingest report.
- :data:`TELEMETRY_SCHEMA`.

Layout and import order: ``docs/ingest.md``.
"""

from pipelines.ingest.build import IngestResult, build_telemetry_day
from pipelines.ingest.config import VehicleConfig, read_vehicle_config
from pipelines.ingest.discover import FileEntry, build_index, day_bounds_us, discover_days, local_days
from pipelines.ingest.errors import IngestError, IngestIssue
from pipelines.ingest.lake import TELEMETRY_SCHEMA, write_partition

__all__ = [
    "TELEMETRY_SCHEMA",
    "FileEntry",
    "IngestError",
    "IngestIssue",
    "IngestResult",
    "VehicleConfig",
    "build_index",
    "build_telemetry_day",
    "day_bounds_us",
    "discover_days",
    "local_days",
    "read_vehicle_config",
    "write_partition",
]
