"""An analyst in a separate process, reading the published warehouse while the pipeline publishes.

Usage: python reader_proc.py <published path> held|fresh. ``held`` keeps one read-only connection
open for the whole run; ``fresh`` opens a new read-only connection for every query. (Two processes,
because DuckDB's Python client caches the database instance by path: inside a process that still
holds a connection, a "new" connection to the same path reuses the open, old file.) Prints "ready",
then queries in a loop until a line arrives on stdin, and prints one JSON object at the end:
{"states": [[published_at, trips, segments, segment kWh], ...], "errors": [...]}.
"""

from __future__ import annotations

import json
import select
import subprocess
import sys
import time
from pathlib import Path

import duckdb

STATE = (
    "SELECT (SELECT value FROM warehouse_info WHERE key = 'published_at'),"
    " (SELECT count(*) FROM trips), (SELECT count(*) FROM segments),"
    " (SELECT coalesce(sum(energy_kwh), 0) FROM segments)"
)


def start(path: Path, mode: str) -> subprocess.Popen:
    """Start a reader process on the published ``path`` (``held`` or ``fresh``); returns once it is ready."""
    proc = subprocess.Popen(
        [sys.executable, __file__, str(path), mode],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def stop(proc: subprocess.Popen) -> dict:
    """Stop a reader started by :func:`start`; its ``{"states": [...], "errors": [...]}``."""
    try:
        out, err = proc.communicate("stop\n", timeout=60)
        assert proc.returncode == 0, err
        return json.loads(out.strip().splitlines()[-1])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def main(path: str, mode: str) -> None:
    held_con = duckdb.connect(path, read_only=True) if mode == "held" else None
    states, errors = [], []
    print("ready", flush=True)
    while not select.select([sys.stdin], [], [], 0)[0]:
        try:
            if held_con is not None:
                states.append(list(held_con.execute(STATE).fetchone()))
            else:
                con = duckdb.connect(path, read_only=True)
                try:
                    states.append(list(con.execute(STATE).fetchone()))
                finally:
                    con.close()
        except Exception as e:  # recorded: the test fails on any
            errors.append(repr(e))
        time.sleep(0.01)
    if held_con is not None:
        held_con.close()
    print(json.dumps({"states": states, "errors": errors}), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
