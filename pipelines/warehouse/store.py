"""The analysts' warehouse: a private build database and its atomically published copy.

DuckDB lets one process hold a database file for writing and no other process open it meanwhile
(not even read-only). So the pipeline writes only ``HOME/.build/warehouse.duckdb``, and
:meth:`Warehouse.publish` checkpoints it and copies it to ``HOME/warehouse.duckdb`` through a
temporary file in ``HOME`` (same file system), ``fsync`` and ``os.replace``. Analysts open only the
published copy, read-only: a reader keeps the inode it opened (the old complete state) while a
publish swaps the name to the new complete file; new readers get the new one. Neither side waits for
the other.

Writers of the build database are serialised by an advisory ``flock`` on ``HOME/.build/warehouse.lock``
held by :meth:`Warehouse.connect` and :meth:`Warehouse.publish`; publish refuses (after a short wait)
while a connection is open, because the copy must not race a write.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import shutil
from collections.abc import Iterable, Iterator, Sequence
from datetime import UTC, datetime
from pathlib import Path

import duckdb
import pandas as pd

from pipelines.layout import SHARD_DAY_GLOB, HomeLayout, LakeLayout
from pipelines.objectstore import ObjectPath, register
from pipelines.quality.quarantine import quarantine_objects
from pipelines.settings import duckdb_memory
from pipelines.storage import file_lock, temp_path

from .runner import install_macros, run_sql
from .sql import load_sql, split_statements, sql_dir

__all__ = [
    "Warehouse",
    "WarehouseBusyError",
    "create_tables",
    "ensure_schema",
    "read_table",
    "refresh_telemetry_view",
]


class WarehouseBusyError(RuntimeError):
    """The build database is held by another connection (this or another process)."""


def ensure_schema(con: duckdb.DuckDBPyConnection) -> None:
    """Create the warehouse tables and their comments (``sql/schema/*.sql``, idempotent).

    Skipped when the database already holds this schema (its digest in ``warehouse_info``, every
    table present): rerunning the comments rewrites the catalogue each time, 0.5-1 s a connection
    and growing with the write-ahead log, and a daily run opens the build database ten times.
    """
    names, digest, tables = _schema()
    if (
        run_sql(con, "table_exists", {"name": "warehouse_info"}).fetchone()[0]
        and run_sql(con, "schema_current", {"digest": digest, "tables": tables}).fetchone()[0]
    ):
        return
    for name in names:
        run_sql(con, f"schema/{name}")
    run_sql(con, "warehouse_info_set", {"key": "schema_digest", "value": digest})


_CREATED = re.compile(r"CREATE TABLE IF NOT EXISTS\s+(\w+)", re.IGNORECASE)


def create_tables(con: duckdb.DuckDBPyConnection, tables: Iterable[str]) -> None:
    """Create these warehouse tables, columns and types only: the ``CREATE TABLE`` statements of their
    ``sql/schema/<table>.sql``, without the comments or the schema digest.

    For a pass's private in-memory database (:func:`pipelines.warehouse.parts.compute_pass`), which
    only needs the tables' types (the empty parts of a pass without telemetry) and is thrown away
    after the pass: the whole schema, comments and all, was 0.08 s of a pass of 0.5 s.
    """
    for table in tables:
        for statement in split_statements(load_sql(f"schema/{table}.sql")):
            if _CREATED.match(statement.strip()):
                con.execute(statement)


def _schema() -> tuple[list[str], str, list[str]]:
    """The schema files' names, the SHA-256 of their names and text, and the tables they create."""
    paths = sorted((sql_dir() / "schema").glob("*.sql"))
    h = hashlib.sha256()
    tables: list[str] = []
    for path in paths:
        text = load_sql(f"schema/{path.name}")
        h.update(path.name.encode() + b"\0" + text.encode() + b"\0")
        tables += _CREATED.findall(text)
    return [p.name for p in paths], h.hexdigest(), sorted(set(tables))


def read_table(
    con: duckdb.DuckDBPyConnection,
    name: str,
    where: str | None = None,
    columns: Sequence[str] | None = None,
) -> pd.DataFrame:
    """A whole table of the main schema as a DataFrame, in primary-key order; empty when the table does
    not exist yet. ``where``: only the rows of this SQL condition (text of the code, never of input);
    ``columns``: only these columns (names from the code), in this order.

    Key order, not storage order: rows land in the order the writers finished (vehicles in parallel,
    a shard-day run before another), and a fit's floating-point sums, its screening and its folds
    follow the row order, so the same rows in another order gave other model tables in the last bits.
    """
    exists = run_sql(con, "table_exists", {"name": name}).fetchone()[0]
    if not exists:
        return pd.DataFrame()
    key = run_sql(con, "table_key", {"name": name}).fetchone()[0]
    # The name and the key columns come from the catalogue, so quoting them as identifiers is safe.
    order = " ORDER BY " + ", ".join(f'"{c}"' for c in key) if key else ""
    condition = f" WHERE {where}" if where else ""
    shown = ", ".join(f'"{c}"' for c in columns) if columns else "*"
    return con.execute(f'SELECT {shown} FROM "{name}"{condition}{order}').df()


def table_columns(con: duckdb.DuckDBPyConnection, name: str) -> list[str]:
    """The columns of a table (or view) of the main schema, in order; empty when it does not exist."""
    return [c for (c,) in run_sql(con, "table_columns", {"name": name}).fetchall()]


def _sql_string(value: str) -> str:
    # DuckDB cannot prepare CREATE VIEW, so the lake path is the one value written into SQL text:
    # quoted as a string literal (quotes doubled), never spliced raw.
    if "\x00" in value:
        raise ValueError("NUL in path")
    return "'" + value.replace("'", "''") + "'"


def refresh_telemetry_view(con: duckdb.DuckDBPyConnection, lake_root: Path | ObjectPath) -> None:
    """(Re)create the ``telemetry`` view over the shard-day objects ``lake_root/telemetry_1hz/date=*/shard=*/``.

    Hive partitioning gives the ``date`` column (local day; ``shard`` is left out); quarantined vehicle-days are left out
    through a copy of the quarantine list (``telemetry_quarantine``) taken now, so the view needs no
    quarantine file at query time. The glob is absolute, so the view works from any working
    directory, including in the published copy. With no Parquet file yet the view is empty but typed.
    An object-store lake gives an ``s3://`` glob: a reader needs it registered
    (``pipelines.objectstore.register``, or httpfs with a secret), see docs/deploy.md.
    """
    lake_root = LakeLayout(lake_root).root.resolve()
    register(con, lake_root)
    LakeLayout(lake_root).refuse_legacy()
    objects = quarantine_objects(lake_root)
    if objects:
        run_sql(con, "telemetry_quarantine", {"paths": [str(p) for p in objects]})
    else:
        run_sql(con, "telemetry_quarantine_clear")
    root = LakeLayout(lake_root).telemetry_root
    if root.is_dir() and next(iter(root.glob(SHARD_DAY_GLOB)), None) is not None:
        glob = _sql_string(str(root / SHARD_DAY_GLOB))
        con.execute(load_sql("telemetry_view").replace("$lake_glob", glob))
    else:
        run_sql(con, "telemetry_view_empty")
    columns = set(table_columns(con, "telemetry"))
    for statement in split_statements(load_sql("telemetry_view_comments")):
        target = statement.split(" IS ", 1)[0]
        if "COLUMN telemetry." in target and target.rsplit(".", 1)[1].strip() not in columns:
            continue  # a lake written without this column: nothing to comment
        con.execute(statement)
    run_sql(con, "warehouse_info_set", {"key": "lake_root", "value": str(lake_root)})


class Warehouse:
    """The warehouse of one ``HOME``: build database, published copy, and the lock between them."""

    def __init__(self, home: Path | ObjectPath, lock_timeout_s: float = 600.0) -> None:
        """``home``: the pipeline's HOME; ``lock_timeout_s``: how long connect() waits for the lock.

        With an object-store HOME the DuckDB files live in its local folder (``EV_ENERGY_WAREHOUSE``)
        and the connections read the lake through fsspec.
        """
        self.layout = HomeLayout(HomeLayout(home).root.resolve())
        self.home = self.layout.local_root
        self.lock_timeout_s = lock_timeout_s
        self._held = False  # within :meth:`held`: connect() does not take the lock again

    @property
    def build_path(self) -> Path:
        """``home/.build/warehouse.duckdb``: the pipeline's private database."""
        return self.layout.build_db

    @property
    def published_path(self) -> Path:
        """``home/warehouse.duckdb``: the copy analysts open read-only."""
        return self.layout.warehouse

    @property
    def lock_path(self) -> Path:
        """Advisory lock serialising writers of the build database and publish."""
        return self.layout.build_lock

    @contextlib.contextmanager
    def _lock(self, timeout_s: float) -> Iterator[None]:
        with file_lock(
            self.lock_path,
            timeout_s,
            what=str(self.build_path),
            holder="connection",
            error=WarehouseBusyError,
        ):
            yield

    def _open(self) -> duckdb.DuckDBPyConnection:
        """The build database, read-write, within ``EV_ENERGY_DUCKDB_MEMORY`` (spilling to the build
        folder beyond it): DuckDB's default limit is 80 % of the RAM, on a machine shared with the
        run's workers."""
        return duckdb.connect(
            str(self.build_path),
            config={"memory_limit": duckdb_memory(), "temp_directory": str(self.layout.duckdb_temp_dir)},
        )

    @contextlib.contextmanager
    def connect(self) -> Iterator[duckdb.DuckDBPyConnection]:
        """A read-write connection to the build database, with the schema ensured; closed on exit.

        Holds the build lock for the duration, so publish() cannot copy mid-write (inside
        :meth:`held`, that block holds it).
        """
        with contextlib.nullcontext() if self._held else self._lock(self.lock_timeout_s):
            con = self._open()
            try:
                ensure_schema(con)
                install_macros(con)
                register(con, self.layout.root)
                yield con
            finally:
                con.close()

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """The build lock over a block that opens connections one after another: a stage that reads,
        computes for a while and then writes closes its connection in between (DuckDB's buffers and
        result memory go with it) and still no other writer or publish() comes between its read and
        its write."""
        with self._lock(self.lock_timeout_s):
            self._held = True
            try:
                yield
            finally:
                self._held = False

    def refresh_telemetry_view(self, con: duckdb.DuckDBPyConnection, lake_root: Path | ObjectPath) -> None:
        """See :func:`refresh_telemetry_view`."""
        refresh_telemetry_view(con, lake_root)

    def add_trip_note(
        self, trip_id: str, note: str, author: str | None = None, decision: str | None = None
    ) -> None:
        """Record an analyst's note (and optional ``keep``/``exclude`` decision) on a trip.

        Written to the build database (the published copy is read-only) and published with the next
        run; the pipeline never deletes notes.
        """
        with self.connect() as con:
            run_sql(
                con,
                "trip_notes_add",
                {"trip_id": trip_id, "author": author, "note": note, "decision": decision},
            )

    def publish(self, wait_s: float = 5.0) -> Path:
        """Copy the finished build database to :attr:`published_path` atomically; returns that path.

        The build database must not be open (no :meth:`connect` context active, here or in another
        process): publish takes the build lock, waiting at most ``wait_s``, then raises
        :class:`WarehouseBusyError`. It opens the database itself to stamp ``published_at`` and
        ``CHECKPOINT`` (so the main file holds every committed change and no WAL is left), closes it,
        copies it to a temporary file in ``HOME``, fsyncs it, renames it over the published copy and
        fsyncs the directory.
        """
        self.home.mkdir(parents=True, exist_ok=True)
        with self._lock(wait_s):
            con = self._open()
            try:
                ensure_schema(con)
                run_sql(
                    con, "warehouse_info_set", {"key": "published_at", "value": datetime.now(UTC).isoformat()}
                )
                con.execute("CHECKPOINT")
            finally:
                con.close()
            wal = self.build_path.with_name(self.build_path.name + ".wal")
            if wal.exists():
                # Another handle on the same database in this process keeps a WAL alive: the main
                # file alone would miss committed changes.
                raise WarehouseBusyError(
                    f"{wal} still exists after checkpoint: the build database is open elsewhere"
                )
            tmp = temp_path(self.published_path)
            try:
                with open(self.build_path, "rb") as src, open(tmp, "wb") as dst:
                    shutil.copyfileobj(src, dst, length=16 * 1024 * 1024)
                    dst.flush()
                    os.fsync(dst.fileno())
                os.replace(tmp, self.published_path)
            finally:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
            dir_fd = os.open(self.home, os.O_RDONLY)
            try:
                os.fsync(dir_fd)
            finally:
                os.close(dir_fd)
        return self.published_path
