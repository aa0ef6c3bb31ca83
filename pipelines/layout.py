"""Where every file lives: the landing zone's folders and every path under HOME, each spelled once.

```
LANDING/<vehicle_id>/...                 raw uploads (read-only to us), vehicle.toml
HOME/lake/telemetry_1hz/date=<D>/shard=<S>/part.parquet   every vehicle of shard S on day D
HOME/lake/ingest_reports/date=<D>/shard=<S>/reports.json   their ingest reports, keyed by vehicle
HOME/lake/quarantine/<asset>/shard=<S>.parquet   the vehicle-days of shard S that failed, with why
HOME/.state/file_index/<vehicle_id>.json   the landing zone's file index (format, time span per file)
HOME/.state/ingested/<vehicle_id>.json     the uploads `ev-energy run` ingested (size:mtime), for the sensor
HOME/.state/locks/<name>.lock             advisory locks of the lake's read-replace-write objects
HOME/.build/lake-staging/<pid>.<random>/  a telemetry stage's vehicle-days before they join their objects
HOME/.build/warehouse-parts/run-<run_id>/ a run's trips and segments parts, until the writer loads them
HOME/.dagster/                           the Dagster instance (unless DAGSTER_HOME says otherwise)
HOME/.build/warehouse.duckdb (+ .lock)   the pipeline's private build database
HOME/.build/duckdb_tmp/                  what its connections spill beyond EV_ENERGY_DUCKDB_MEMORY
HOME/warehouse.duckdb                    the published copy analysts open read-only
HOME/published/                          coefficient tables, fits, predictions, report.html
HOME/logs/<run>.log                      the full log of one `ev-energy run`
```

HOME may be an object store (``EV_ENERGY_HOME=s3://bucket/prefix``, a
:class:`pipelines.objectstore.ObjectPath`): then ``lake/`` and ``published/`` are objects under it, and
what must stay on a POSIX disk (``.state``, ``.build``, ``.dagster``, ``logs``, ``warehouse.duckdb``)
lives in its local folder (``EV_ENERGY_WAREHOUSE``), laid out the same way.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from datetime import date
from pathlib import Path, PurePosixPath

from pipelines.objectstore import ObjectPath, is_uri
from pipelines.shards import shard_key, shard_of

VEHICLE_ID_RE = re.compile(r"^[A-Za-z0-9_-]{1,64}$")
VEHICLE_CONFIG = "vehicle.toml"
# Files a user may keep beside the logs (their own DBC, notes, exports) that are not uploads.
NOT_UPLOADS = (".dbc", ".json", ".md", ".toml")
# The old lake layout's first folder level (one file per vehicle-day): what migrate-lake looks for.
LEGACY_PREFIX = "vehicle="
SHARD_DAY_OBJECT = "part.parquet"
# Every shard-day object under telemetry_1hz/ (what the warehouse's telemetry view reads).
SHARD_DAY_GLOB = f"date=*/shard=*/{SHARD_DAY_OBJECT}"


def is_upload(relative: str | PurePosixPath) -> bool:
    """Whether a file of a vehicle folder (path relative to it) is a logger upload the pipeline reads.

    Hidden files and folders (editors' and sync tools' droppings), ``vehicle.toml`` and side files
    of the user's own are not. The sensor, the freshness check and the ingest index all use this one
    rule, so a file that triggers a run is a file the run reads.
    """
    # Split by hand: a run tests each upload several times, and parsing it as a path was most of that.
    parts = [part for part in str(relative).split("/") if part not in ("", ".")]
    if not parts or any(part.startswith(".") for part in parts):
        return False
    name = parts[-1]
    return name != VEHICLE_CONFIG and PurePosixPath(name).suffix.lower() not in NOT_UPLOADS


def upload_files(vehicle_dir: Path) -> list[Path]:
    """Every upload of a vehicle folder, recursively, sorted by path.

    As ``sorted(p for p in vehicle_dir.rglob("*") if p.is_file() and is_upload(...))``, from the
    directory entries alone: a run lists each folder several times (the index, the days, the
    ingest), and the paths' own tests were two thirds of the time (35 ms for 1 162 uploads).
    Symbolic links to folders are not followed, a folder that cannot be read is skipped, a
    missing one has no uploads (all three as ``rglob``).
    """
    found: list[tuple[tuple[str, ...], str]] = []

    def walk(folder: str, parts: tuple[str, ...]) -> None:
        try:
            with os.scandir(folder) as entries:
                listed = list(entries)
        except (FileNotFoundError, NotADirectoryError, PermissionError):
            return
        for entry in listed:
            relative = (*parts, entry.name)
            if entry.is_dir(follow_symlinks=False):
                walk(entry.path, relative)
            elif entry.is_file() and is_upload("/".join(relative)):
                found.append((relative, entry.path))

    walk(str(vehicle_dir), ())
    return [Path(path) for _, path in sorted(found)]  # by parts, as paths compare


@dataclass(frozen=True)
class LandingLayout:
    """The landing zone: one folder per vehicle, ``<root>/<vehicle_id>/``."""

    root: Path

    def vehicle_dir(self, vehicle_id: str) -> Path:
        return Path(self.root) / vehicle_id

    def vehicle_ids(self) -> list[str]:
        """Vehicle folders with a valid id, sorted; other entries are not vehicles."""
        root = Path(self.root)
        if not root.is_dir():
            return []
        return sorted(p.name for p in root.iterdir() if p.is_dir() and VEHICLE_ID_RE.match(p.name))


@dataclass(frozen=True)
class LakeLayout:
    """The Parquet lake, ``HOME/lake``: Hive-partitioned telemetry, ingest reports, quarantine.

    ``root``: a local folder or an object-store prefix (both spell children with ``/``).
    """

    root: Path | ObjectPath

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", as_location(self.root))

    @property
    def telemetry_root(self) -> Path | ObjectPath:
        return self.root / "telemetry_1hz"

    def shard_day(self, day: date, shard: str) -> Path | ObjectPath:
        """The one telemetry object of a shard-day: every vehicle of ``shard`` on ``day``, a row group each."""
        return self.telemetry_root / f"date={day.isoformat()}" / f"shard={shard}" / SHARD_DAY_OBJECT

    def partition(self, vehicle_id: str, day: date) -> Path | ObjectPath:
        """The object that holds ``vehicle_id``'s telemetry of ``day`` (its shard's, shared)."""
        return self.shard_day(day, shard_key(shard_of(vehicle_id)))

    def shard_reports(self, day: date, shard: str) -> Path | ObjectPath:
        """The ingest reports of a shard-day, one JSON object keyed by vehicle."""
        return self.root / "ingest_reports" / f"date={day.isoformat()}" / f"shard={shard}" / "reports.json"

    def reports(self, vehicle_id: str, day: date) -> Path | ObjectPath:
        """The object that holds ``vehicle_id``'s ingest report of ``day`` (its shard's, shared)."""
        return self.shard_reports(day, shard_key(shard_of(vehicle_id)))

    def legacy_telemetry(self) -> list[Path | ObjectPath]:
        """The vehicle-day files of the old layout, ``telemetry_1hz/vehicle=<id>/date=<D>/part-0.parquet``
        (``ev-energy migrate-lake`` moves them into shard-day objects)."""
        return sorted(self.telemetry_root.glob(f"{LEGACY_PREFIX}*/date=*/*.parquet"))

    def refuse_legacy(self) -> None:
        """Refuse a lake that still holds the old per-vehicle-day layout, naming it and the fix."""
        root = self.telemetry_root
        old = next(iter(root.glob(f"{LEGACY_PREFIX}*")), None) if root.is_dir() else None
        if old is not None:
            raise ValueError(
                f"{old} is the old lake layout (one file per vehicle-day, telemetry_1hz/vehicle=<id>/date=<D>/); "
                "this version writes one object per shard-day: run `ev-energy migrate-lake HOME` once "
                "(it moves every vehicle-day into its shard-day object, then removes the old files)"
            )
        if self.legacy_quarantine().exists():
            raise ValueError(
                f"{self.legacy_quarantine()} is the old lake-wide quarantine; this version keeps one "
                "object per shard (quarantine/telemetry_1hz/shard=<S>.parquet): run "
                "`ev-energy migrate-lake HOME` once (it splits it, then removes the old object)"
            )

    def legacy_report(self, vehicle_id: str, day: date) -> Path | ObjectPath:
        """An old layout's ingest report, ``ingest_reports/vehicle=<id>/date=<D>/report.json``."""
        return (
            self.root
            / "ingest_reports"
            / f"{LEGACY_PREFIX}{vehicle_id}"
            / f"date={day.isoformat()}"
            / "report.json"
        )

    def quarantine(self, shard: str, asset: str = "telemetry_1hz") -> Path | ObjectPath:
        """The quarantine object of one shard: written only under that shard's lock, like its shard-days."""
        return self.root / "quarantine" / asset / f"shard={shard}.parquet"

    def quarantine_objects(self, asset: str = "telemetry_1hz") -> list[Path | ObjectPath]:
        """Every shard's quarantine object of ``asset`` that exists, sorted."""
        folder = self.root / "quarantine" / asset
        return sorted(folder.glob("shard=*.parquet")) if folder.is_dir() else []

    def legacy_quarantine(self, asset: str = "telemetry_1hz") -> Path | ObjectPath:
        """The old lake-wide quarantine object, ``quarantine/<asset>.parquet`` (migrate-lake splits it)."""
        return self.root / "quarantine" / f"{asset}.parquet"


def as_location(value: str | os.PathLike[str] | ObjectPath) -> Path | ObjectPath:
    """A local ``Path`` for a path or a string, the object itself for an object-store location."""
    if isinstance(value, ObjectPath):
        return value
    if is_uri(value):
        # Its endpoint and local folder come from the environment: pipelines.settings.home_location.
        raise ValueError(f"{value} is an object-store URI: build it with settings.home_location")
    return Path(value)


@dataclass(frozen=True)
class HomeLayout:
    """Everything the pipeline writes, under one ``HOME`` (a local folder or an object-store prefix)."""

    root: Path | ObjectPath

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", as_location(self.root))

    @property
    def remote(self) -> bool:
        """Whether HOME is an object store (then only the lake and published/ live there)."""
        return not isinstance(self.root, Path)

    @property
    def local_root(self) -> Path:
        """Where the files that need a POSIX disk live: HOME itself, or a remote HOME's local folder."""
        if isinstance(self.root, Path):
            return self.root
        if self.root.local is None:
            raise ValueError(
                f"HOME {self.root} is an object store: set EV_ENERGY_WAREHOUSE to a local folder for "
                "the warehouse, its build copy, the file index and the logs"
            )
        return self.root.local

    @property
    def lake(self) -> LakeLayout:
        return LakeLayout(self.root / "lake")

    @property
    def state_dir(self) -> Path:
        """Private bookkeeping: the landing zone's file index."""
        return self.local_root / ".state"

    @property
    def file_index_dir(self) -> Path:
        return self.state_dir / "file_index"

    def file_index(self, vehicle_id: str) -> Path:
        return self.file_index_dir / f"{vehicle_id}.json"

    def ingested(self, vehicle_id: str) -> Path:
        """The uploads of one vehicle that `ev-energy run` ingested, with their fingerprints."""
        return self.state_dir / "ingested" / f"{vehicle_id}.json"

    @property
    def dagster_home(self) -> Path:
        """The default Dagster instance: the command line and the UI record their runs here."""
        return self.local_root / ".dagster"

    @property
    def build_dir(self) -> Path:
        return self.local_root / ".build"

    @property
    def build_db(self) -> Path:
        """The pipeline's private database: the only DuckDB file it writes."""
        return self.build_dir / "warehouse.duckdb"

    @property
    def build_lock(self) -> Path:
        return self.build_dir / "warehouse.lock"

    @property
    def duckdb_temp_dir(self) -> Path:
        """Where the build connections spill what exceeds their memory limit (local disk)."""
        return self.build_dir / "duckdb_tmp"

    @property
    def warehouse(self) -> Path:
        """The published warehouse analysts open read-only."""
        return self.local_root / "warehouse.duckdb"

    @property
    def published_dir(self) -> Path | ObjectPath:
        return self.root / "published"

    @property
    def logs_dir(self) -> Path:
        return self.local_root / "logs"

    @property
    def written_trees(self) -> list[Path]:
        """The local folders the pipeline writes files into through temporary files (searched recursively).

        An object store has no temporary objects (a write is one PUT), so a remote lake is not listed.
        """
        trees = [self.state_dir, self.build_dir]
        return trees if self.remote else [self.lake.root, self.published_dir, *trees]

    def lock(self, name: str) -> Path:
        """An advisory lock file (``pipelines.storage.file_lock``) on this host's disk."""
        return self.state_dir / "locks" / f"{name}.lock"

    @property
    def lake_staging(self) -> Path:
        """Where a telemetry stage keeps its built vehicle-days until it writes their shard-day objects."""
        return self.build_dir / "lake-staging"

    @property
    def warehouse_parts(self) -> Path:
        """Where the warehouse stages' workers write their trips and segments parts (``pipelines.warehouse.parts``)."""
        return self.build_dir / "warehouse-parts"

    def run_log(self, name: str) -> Path:
        """The full log of one `ev-energy run` (Dagster's records and the pipeline's warnings)."""
        return self.logs_dir / f"{name}.log"
