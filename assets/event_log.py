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

``ev-energy run`` opens a local instance with this storage (:func:`open_instance`); the
tables and files are Dagster's own, so the UI and the daemon read them with the stock class.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import dagster as dg
from dagster._core.instance.ref import InstanceRef
from dagster._core.storage.event_log import SqliteEventLogStorage
from dagster._core.storage.event_log.schema import SqlEventLogStorageTable
from dagster._serdes.config_class import ConfigurableClassData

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
