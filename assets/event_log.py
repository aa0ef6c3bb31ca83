"""Dagster's SQLite event log, with a step's partition materializations written in one transaction.

A step that materializes an asset over many partitions (a shard's 727 days of the two-year default)
reports one materialization event per partition. Dagster's SQLite storage writes each in its own
pair of transactions (the run's file, then the asset index), on a connection made and closed per
event: about 10 ms an event, 25 s of the two-year run for three assets. Dagster hands such a step's
events over as one batch when ``DAGSTER_EVENT_BATCH_SIZE`` is set (:data:`pipelines.settings.
DAGSTER_DEFAULTS`) and leaves the batch to the storage's ``store_event_batch``; PostgreSQL's writes it
at once, SQLite's stock one loops over ``store_event``. This one writes it as PostgreSQL's does: every
row in one statement per file, the asset's tags in the same transaction as its index rows, and the
asset's latest-materialization entry from the batch's last event, which is what the loop leaves too.

A run's own file (``<run id>.db``) is created by Dagster with its whole schema, statement by
statement, each its own transaction: 0.2-0.3 s a run, paid again by every run (a daily run is two).
This storage creates the schema once per Dagster version, in a template file beside the runs', and
gives each new run a copy of it (:meth:`BatchedSqliteEventLogStorage._connect`).

``ev-energy run`` opens a local instance with this storage (:func:`open_instance`); the
tables and files are Dagster's own, so the UI and the daemon read them with the stock class.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import dagster as dg
from dagster._core.instance.ref import InstanceRef
from dagster._core.storage.event_log import SqliteEventLogStorage
from dagster._core.storage.event_log.schema import SqlEventLogStorageTable
from dagster._core.storage.event_log.sqlite.sqlite_event_log import INDEX_SHARD_NAME
from dagster._serdes.config_class import ConfigurableClassData
from sqlalchemy import create_engine
from sqlalchemy.engine import Connection
from sqlalchemy.pool import NullPool

# Dagster's storage of a dagster.yaml that names none: runs, events and schedules in SQLite files.
DEFAULT_SQLITE_STORAGE = ("dagster._core.storage.sqlite_storage", "DagsterSqliteStorage")
# Only these go into the index the way a materialization does; any other batch takes the stock path.
BATCHED_KINDS = (
    frozenset({dg.DagsterEventType.ASSET_MATERIALIZATION}),
    frozenset({dg.DagsterEventType.ASSET_OBSERVATION}),
)


class BatchedSqliteEventLogStorage(SqliteEventLogStorage):
    """:class:`SqliteEventLogStorage` whose ``store_event_batch`` writes a batch in one transaction
    per file instead of two per event (the module's docstring says why)."""

    @classmethod
    def from_config_value(
        cls, inst_data: ConfigurableClassData | None, config_value: Mapping[str, Any]
    ) -> BatchedSqliteEventLogStorage:
        """This class from its ``dagster.yaml`` entry (the parent's would build itself)."""
        return cls(inst_data=inst_data, **config_value)

    @contextmanager
    def _connect(self, shard: str) -> Iterator[Connection]:
        """Dagster's connection to ``shard``; a run's file that does not exist yet is first made a
        copy of the template, so Dagster finds its schema there instead of creating it."""
        new = shard not in self._initialized_dbs and shard != INDEX_SHARD_NAME
        if new and self._run_file_from_template(shard):
            self._initialized_dbs.add(shard)  # the template is stamped with this version's migrations
        with super()._connect(shard) as conn:
            yield conn

    def _run_file_from_template(self, shard: str) -> bool:
        """Create ``shard``'s file as a copy of the template; False when it already exists (another
        process made it: never replaced) or there is no template to copy (Dagster then creates it)."""
        target = Path(self.path_for_shard(shard))
        if target.exists():
            return False
        template = self._run_template()
        if template is None:
            return False
        partial = target.with_name(f".{target.name}.{os.getpid()}.partial")
        shutil.copyfile(template, partial)
        try:
            os.link(partial, target)  # no-clobber: a file another process made meanwhile is kept
        except FileExistsError:
            return False
        finally:
            partial.unlink(missing_ok=True)
        return True

    def _run_template(self) -> Path | None:
        """The empty run file of this Dagster version (schema and migration stamp), made once by
        Dagster's own initialisation; None if it cannot be made (a read-only folder)."""
        # Not ``*.db``: Dagster lists runs by that suffix.
        template = Path(self._base_dir) / f".run-template-{dg.__version__}.sqlite"
        if template.exists():
            return template
        partial = template.with_name(f"{template.name}.{os.getpid()}.partial")
        try:
            engine = create_engine(f"sqlite:///{partial.absolute()}", poolclass=NullPool)
            try:
                self._initdb(engine)
            finally:
                engine.dispose()
            # Its last connection closed, SQLite has moved the write-ahead log into the file.
            if Path(f"{partial}-wal").exists():
                return None
            os.replace(partial, template)
        except OSError:
            return None
        finally:
            partial.unlink(missing_ok=True)
        return template

    def store_event_batch(self, events: Sequence[dg.EventLogEntry]) -> None:
        """Store a step's batch of materializations (or observations) of one run at once."""
        kinds = frozenset(e.get_dagster_event().event_type for e in events if e.is_dagster_event)
        if (
            not events
            or kinds not in BATCHED_KINDS
            or len({e.run_id for e in events}) != 1
            or not all(e.is_dagster_event and e.get_dagster_event().asset_key for e in events)
        ):
            super().store_event_batch(events)
            return
        rows = [self._event_to_row(e) for e in events]
        with self.run_connection(events[0].run_id) as conn:
            conn.execute(SqlEventLogStorageTable.insert(), rows)
        with self.index_transaction() as conn:
            # The index's ids, in the events' order: the tags and the asset entry point at them.
            returning = SqlEventLogStorageTable.insert().returning(
                SqlEventLogStorageTable.c.id, sort_by_parameter_order=True
            )
            ids = [int(row[0]) for row in conn.execute(returning, rows)]
            self._store_asset_event_tags(conn, events, ids)
            for event, event_id in latest_by_asset(events, ids).values():
                self._store_asset_event(conn, event, event_id)


def latest_by_asset(
    events: Sequence[dg.EventLogEntry], ids: Sequence[int]
) -> Mapping[dg.AssetKey, tuple[dg.EventLogEntry, int]]:
    """Each asset's last event of a batch and its index id: the entry the per-event loop leaves."""
    latest: dict[dg.AssetKey, tuple[dg.EventLogEntry, int]] = {}
    for event, event_id in zip(events, ids, strict=True):
        latest[event.get_dagster_event().asset_key] = (event, event_id)
    return latest


def instance_ref(instance_dir: Path) -> InstanceRef:
    """The reference of ``instance_dir``'s instance (its ``dagster.yaml``), with
    :class:`BatchedSqliteEventLogStorage` as the event log when that is Dagster's default SQLite one; a
    chosen storage (PostgreSQL, which batches by itself) is left as configured."""
    ref = InstanceRef.from_dir(str(instance_dir))
    storage = ref.storage_data
    if storage is None or (storage.module_name, storage.class_name) != DEFAULT_SQLITE_STORAGE:
        return ref
    events = Path(storage.config_dict["base_dir"]) / "history" / "runs"  # where the default keeps them
    store = {"module": __name__, "class": BatchedSqliteEventLogStorage.__name__}
    overrides = {"event_log_storage": {**store, "config": {"base_dir": str(events)}}}
    return InstanceRef.from_dir(str(instance_dir), overrides=overrides)


def open_instance(instance_dir: Path) -> dg.DagsterInstance:
    """The instance of :func:`instance_ref`."""
    return dg.DagsterInstance.from_ref(instance_ref(instance_dir))
