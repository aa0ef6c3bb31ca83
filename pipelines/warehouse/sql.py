"""Load the project's SQL files and split them into statements.

The SQL lives in the repository's ``sql/`` directory, next to the package (``pipelines/`` and ``sql/``
share the repository root), so it works from a checkout and from an editable install. Set
``EV_ENERGY_SQL_DIR`` to point at another copy (e.g. a deployed image that ships ``sql/`` elsewhere).
"""

from __future__ import annotations

import os
from functools import cache
from pathlib import Path

__all__ = ["load_sql", "split_statements", "sql_dir"]


def sql_dir() -> Path:
    """The directory holding the SQL files (``EV_ENERGY_SQL_DIR`` or ``<repo>/sql``)."""
    override = os.environ.get("EV_ENERGY_SQL_DIR")
    if override:
        return Path(override).resolve()
    return Path(__file__).resolve().parents[2] / "sql"


@cache
def _read(path: Path) -> str:
    return path.read_text(encoding="utf-8")


def load_sql(name: str) -> str:
    """Return the text of ``sql/<name>`` (``.sql`` appended when missing), e.g. ``"schema/trips"``."""
    if not name.endswith(".sql"):
        name += ".sql"
    path = (sql_dir() / name).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"SQL file {name!r} not found in {sql_dir()}")
    return _read(path)


def split_statements(script: str) -> list[str]:
    """Split a SQL script on ``;`` outside quotes and comments.

    DuckDB's Python ``execute`` binds parameters to a single statement only, so a parametrised file
    with several statements is run one statement at a time. Comments are dropped (they may
    mention parameters the statement does not use).
    """
    statements: list[str] = []
    buf: list[str] = []
    i, n = 0, len(script)
    quote: str | None = None
    has_code = False
    while i < n:
        ch = script[i]
        if quote:
            buf.append(ch)
            if ch == quote:
                quote = None
            i += 1
            continue
        if ch == "-" and script.startswith("--", i):
            end = script.find("\n", i)
            i = n if end < 0 else end  # comments are dropped: they may mention $params
            continue
        if ch == "/" and script.startswith("/*", i):
            end = script.find("*/", i + 2)
            i = n if end < 0 else end + 2
            continue
        if ch in ("'", '"'):
            quote = ch
            has_code = True
            buf.append(ch)
        elif ch == ";":
            if has_code:
                statements.append("".join(buf).strip())
            buf, has_code = [], False
        else:
            if not ch.isspace():
                has_code = True
            buf.append(ch)
        i += 1
    if has_code:
        statements.append("".join(buf).strip())
    return statements
