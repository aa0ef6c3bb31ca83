"""The batched SQLite event log (assets/event_log.py): a step's partition materializations stored at
once leave the instance as Dagster's own per-event storage leaves it."""

import sqlite3
from contextlib import AbstractContextManager
from pathlib import Path
from typing import Any

import dagster as dg
import pytest
from dagster._core.storage.event_log import SqliteEventLogStorage

from assets.event_log import BatchedSqliteEventLogStorage, instance_ref, open_instance

DAYS = dg.DailyPartitionsDefinition(start_date="2013-01-01", end_date="2013-01-21")


@dg.asset(partitions_def=DAYS, backfill_policy=dg.BackfillPolicy.single_run())
def daily(context: dg.AssetExecutionContext) -> dg.Output[None]:
    """Twenty partitions in one step, as the pipeline's assets take a shard's days."""
    return dg.Output(None, metadata={"days": len(context.partition_keys)}, tags={"ev/kind": "test"})


JOB = dg.Definitions(assets=[daily], jobs=[dg.define_asset_job("all_days", [daily])]).resolve_job_def(
    "all_days"
)


def run_all_days(instance: dg.DagsterInstance) -> None:
    keys = DAYS.get_partition_keys()
    tags = {"dagster/asset_partition_range_start": keys[0], "dagster/asset_partition_range_end": keys[-1]}
    assert JOB.execute_in_process(instance=instance, tags=tags).success


def index_rows(instance_dir: Path) -> dict[str, list[tuple]]:
    """What the asset index holds of the run, without its ids and times."""
    with sqlite3.connect(instance_dir / "history" / "runs" / "index.db") as con:
        events = con.execute(
            "SELECT dagster_event_type, asset_key, partition FROM event_logs "
            "WHERE dagster_event_type = 'ASSET_MATERIALIZATION' ORDER BY partition"
        ).fetchall()
        # Every tag row points at the index row of its own partition's event (a data version is
        # the run's own, so only its presence compares).
        tags = con.execute(
            "SELECT t.key, IIF(t.key = 'dagster/data_version', '', t.value), e.partition "
            "FROM asset_event_tags t JOIN event_logs e ON e.id = t.event_id ORDER BY e.partition, t.key"
        ).fetchall()
    return {"events": events, "tags": tags}


@pytest.fixture
def batches(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DAGSTER_EVENT_BATCH_SIZE", "1000")


def test_a_local_instance_gets_the_batched_event_log_a_chosen_storage_is_left(tmp_path: Path) -> None:
    local = tmp_path / "local"
    local.mkdir()
    (local / "dagster.yaml").write_text("telemetry:\n  enabled: false\n")
    ref = instance_ref(local)
    assert ref.storage_data.class_name == "CompositeStorage"
    assert "BatchedSqliteEventLogStorage" in ref.storage_data.config_yaml
    assert (
        str(local / "history" / "runs") in ref.storage_data.config_yaml
    )  # where Dagster's default keeps them

    chosen = tmp_path / "postgres"
    chosen.mkdir()
    (chosen / "dagster.yaml").write_text("storage:\n  postgres:\n    postgres_url: postgresql://u:p@h/db\n")
    assert instance_ref(chosen).storage_data.class_name == "DagsterPostgresStorage"


def test_a_batch_is_stored_as_dagster_stores_it_event_by_event(
    tmp_path: Path, batches: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    ours, stock = tmp_path / "ours", tmp_path / "stock"
    for folder in (ours, stock):
        folder.mkdir()
    with open_instance(ours) as instance:
        assert isinstance(instance.event_log_storage, BatchedSqliteEventLogStorage)
        run_all_days(instance)
        ours_parts = instance.get_materialized_partitions(daily.key)
        ours_last = instance.get_latest_materialization_event(daily.key)
    with dg.DagsterInstance.from_config(str(stock)) as instance:
        assert type(instance.event_log_storage).__name__ == "SqliteEventLogStorage"
        run_all_days(instance)
        stock_parts = instance.get_materialized_partitions(daily.key)
    assert ours_parts == stock_parts == set(DAYS.get_partition_keys())
    assert index_rows(ours) == index_rows(stock)
    assert len(index_rows(ours)["events"]) == 20
    # The asset's latest entry is the batch's last event, as the per-event loop leaves it.
    with sqlite3.connect(ours / "history" / "runs" / "index.db") as con:
        (last_partition,) = con.execute(
            "SELECT partition FROM event_logs WHERE dagster_event_type = 'ASSET_MATERIALIZATION' "
            "ORDER BY id DESC LIMIT 1"
        ).fetchone()
    assert ours_last is not None and ours_last.dagster_event.partition == last_partition


def test_a_batch_takes_one_connection_per_file_not_two_per_event(
    tmp_path: Path, batches: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    counted: list[str] = []
    connect = BatchedSqliteEventLogStorage._connect

    def counting(self: BatchedSqliteEventLogStorage, shard: str) -> AbstractContextManager[Any]:
        counted.append(shard)
        return connect(self, shard)

    with open_instance(tmp_path) as instance:
        run_all_days(instance)  # the first run creates the files
        again = materializations(instance)
        monkeypatch.setattr(BatchedSqliteEventLogStorage, "_connect", counting)
        instance.event_log_storage.store_event_batch(again)
    assert sorted(counted) == sorted([again[0].run_id, "index"])


def materializations(instance: dg.DagsterInstance) -> list[dg.EventLogEntry]:
    """The last run's twenty materialization events, to store again as one batch."""
    run = instance.get_runs(limit=1)[0]
    records = instance.all_logs(run.run_id, of_type=dg.DagsterEventType.ASSET_MATERIALIZATION)
    assert len(records) == 20
    return list(records)


def schema(db: Path) -> tuple[list[tuple], list[tuple], str]:
    """A SQLite file's tables and indexes, its migration stamp and its journal mode."""
    con = sqlite3.connect(db)
    try:
        objects = sorted(con.execute("SELECT type, name, tbl_name, sql FROM sqlite_master").fetchall())
        return (
            objects,
            con.execute("SELECT * FROM alembic_version").fetchall(),
            con.execute("PRAGMA journal_mode").fetchone()[0],
        )
    finally:
        con.close()


def test_a_new_runs_file_is_the_template_dagster_made_once(tmp_path: Path) -> None:
    ours = BatchedSqliteEventLogStorage(str(tmp_path / "ours"))
    stock = SqliteEventLogStorage(str(tmp_path / "stock"))
    for storage in (ours, stock):
        for run_id in ("first", "second"):
            with storage.run_connection(run_id):
                pass
    templates = list((tmp_path / "ours").glob(".run-template-*.sqlite"))
    assert [t.name for t in templates] == [f".run-template-{dg.__version__}.sqlite"]
    # Each run's file is what Dagster's own creation leaves: the same schema, stamp and WAL mode.
    for run_id in ("first", "second"):
        assert schema(tmp_path / "ours" / f"{run_id}.db") == schema(tmp_path / "stock" / f"{run_id}.db")
    assert sorted(ours.get_all_run_ids()) == ["first", "second"]  # the template is not a run
    assert not list((tmp_path / "ours").glob("*.partial"))


def test_an_existing_runs_file_is_never_replaced_by_the_template(tmp_path: Path) -> None:
    with open_instance(tmp_path) as instance:
        run_all_days(instance)
        run_id = instance.get_runs(limit=1)[0].run_id
        before = len(instance.all_logs(run_id))
    # A fresh storage (another process: nothing initialised yet) finds the run's file and keeps it,
    # and Dagster's stock class (the UI's) reads it.
    again = BatchedSqliteEventLogStorage(str(tmp_path / "history" / "runs"))
    with again.run_connection(run_id):
        pass
    assert len(again.get_logs_for_run(run_id)) == before > 20
    with dg.DagsterInstance.from_config(str(tmp_path)) as stock:
        assert type(stock.event_log_storage).__name__ == "SqliteEventLogStorage"
        assert len(stock.all_logs(run_id)) == before
        assert stock.get_materialized_partitions(daily.key) == set(DAYS.get_partition_keys())
