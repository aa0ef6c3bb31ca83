"""Run a SQL file from ``sql/`` statement by statement with DuckDB parameters."""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import duckdb

from .sql import load_sql, split_statements

__all__ = ["install_macros", "run_sql", "single_threaded", "transaction"]

_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def run_sql(
    con: duckdb.DuckDBPyConnection, name: str, params: Mapping[str, Any] | None = None
) -> duckdb.DuckDBPyConnection:
    """Execute every statement of ``sql/<name>``; returns the connection after the last one.

    Each statement receives exactly the ``$name`` parameters it references: DuckDB rejects named
    parameters a statement does not use, and binds parameters to one statement at a time. Values are
    never formatted into the SQL text.
    """
    params = dict(params or {})
    result = con
    for statement in split_statements(load_sql(name)):
        used = set(_PARAM.findall(statement))
        missing = used - params.keys()
        if missing:
            raise KeyError(f"sql/{name}: missing parameters {sorted(missing)}")
        result = con.execute(statement, {k: params[k] for k in used}) if used else con.execute(statement)
    return result


def install_macros(con: duckdb.DuckDBPyConnection) -> duckdb.DuckDBPyConnection:
    """Define the regressor formulas of ``sql/regressors.sql`` as TEMP macros on ``con`` (idempotent).

    ``sql/trips.sql`` and ``sql/segments.sql`` call them, so every connection that runs those files
    needs this first; TEMP macros live and die with the connection and are never stored in a file.
    """
    return run_sql(con, "regressors")


@contextmanager
def single_threaded(con: duckdb.DuckDBPyConnection) -> Iterator[duckdb.DuckDBPyConnection]:
    """Run the body on one DuckDB thread, then restore the connection's thread count.

    DuckDB's threads each sum their share of a group's doubles and combine the partial sums in the
    order they finish, so two builds of the same trips differed in the last bit (28 of 1 824 trips at
    two years; one in six on three days), and every fit and prediction after them with it. On one
    thread every sum adds its rows in the same order: a rebuild is identical to the bit. (Ordered
    aggregates, ``sum(x ORDER BY ts)``, are as exact but sort once per aggregate: 170 times slower on
    14 sums; DuckDB's compensated ``fsum`` still differed in 376 of 2 400 groups.)
    """
    threads = con.execute("SELECT current_setting('threads')").fetchone()[0]
    con.execute("SET threads = 1")
    try:
        yield con
    finally:
        con.execute(f"SET threads = {int(threads)}")


@contextmanager
def transaction(con: duckdb.DuckDBPyConnection) -> Iterator[duckdb.DuckDBPyConnection]:
    """``BEGIN`` ... ``COMMIT``, rolled back if the body raises."""
    con.begin()
    try:
        yield con
    except BaseException:
        con.rollback()
        raise
    con.commit()
