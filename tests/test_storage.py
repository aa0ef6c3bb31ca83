"""The atomic writers and the sweep of the temporary files a killed writer leaves."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pipelines.storage import (
    TEMP_NAME_RE,
    HeldSqliteFiles,
    atomic_path,
    atomic_write_text,
    clean_temporaries,
    temp_path,
)


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "sub" / "a.txt"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.txt"]


def test_failed_write_keeps_the_previous_version(tmp_path: Path) -> None:
    target = tmp_path / "t.parquet"
    pq.write_table(pa.table({"x": [1, 2, 3]}), target)
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"PAR1 half a file")
        raise RuntimeError("the writer fails mid-file")
    assert pq.read_table(target).column("x").to_pylist() == [1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.parquet"]


def test_temporary_names_carry_the_writer_pid(tmp_path: Path) -> None:
    with atomic_path(tmp_path / "x.csv") as tmp:
        match = TEMP_NAME_RE.match(tmp.name)
        assert match is not None and int(match["pid"]) == os.getpid()
    match = TEMP_NAME_RE.match(temp_path(tmp_path / "warehouse.duckdb").name)
    assert match is not None and int(match["pid2"]) == os.getpid()
    assert TEMP_NAME_RE.match("part-0.parquet") is None
    assert TEMP_NAME_RE.match(".hidden.txt") is None


_WRITER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from pipelines.storage import atomic_path
    with atomic_path(Path(sys.argv[1])) as tmp:
        with open(tmp, "w") as f:
            f.write("a,b\\n1,")  # half a CSV row
            f.flush()
            print("writing", flush=True)
            time.sleep(60)
    """
)


def _start_writer(target: Path) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(target)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "writing"
    return proc


def test_sigkill_mid_write_keeps_the_target_and_the_sweep_removes_the_leftover(tmp_path: Path) -> None:
    target = tmp_path / "published" / "coefficients.csv"
    atomic_write_text(target, "a,b\n1,2\n")
    proc = _start_writer(target)
    live = [p for p in target.parent.iterdir() if p != target]
    assert len(live) == 1
    # While the writer lives, its temporary file is about to be renamed: the sweep must keep it.
    assert clean_temporaries([tmp_path]) == []
    assert live[0].exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert target.read_text() == "a,b\n1,2\n"
    assert live[0].exists()
    assert clean_temporaries([tmp_path]) == live
    assert sorted(p.name for p in target.parent.iterdir()) == ["coefficients.csv"]


def test_sweep_of_top_level_folders_is_not_recursive(tmp_path: Path) -> None:
    dead = _dead_pid()
    top = tmp_path / f".warehouse.duckdb.tmp-{dead}"
    deep = tmp_path / "deep" / f".warehouse.duckdb.tmp-{dead}"
    deep.parent.mkdir()
    top.write_bytes(b"x")
    deep.write_bytes(b"x")
    assert clean_temporaries([], folders=[tmp_path, tmp_path / "missing"]) == [top]
    assert deep.exists()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    time.sleep(0.01)
    return proc.pid


def test_a_held_sqlite_file_keeps_its_log_across_other_connections_closes(tmp_path: Path) -> None:
    db = tmp_path / "a.db"
    with sqlite3.connect(db) as setup:
        setup.execute("PRAGMA journal_mode=WAL")
        setup.execute("CREATE TABLE t (x INTEGER)")
    setup.close()
    wal = tmp_path / "a.db-wal"
    assert not wal.exists()  # the last connection's close checkpointed and deleted the log

    (tmp_path / "notes.db").write_text("not a database")
    with HeldSqliteFiles() as held:
        held.hold(db)
        held.hold(db)  # held once
        held.hold(tmp_path / "notes.db")  # not SQLite: left alone
        held.hold(tmp_path / "missing.db")
        assert held.held == [db]
        for i in range(3):
            writer = sqlite3.connect(db)
            with writer:
                writer.execute("INSERT INTO t VALUES (?)", (i,))
            writer.close()
            assert wal.exists()  # not checkpointed away by every close
        reader = sqlite3.connect(db)
        assert reader.execute("SELECT count(*) FROM t").fetchone() == (3,)
        reader.close()
    assert held.held == [] and not wal.exists()  # released: the last close checkpointed
    reader = sqlite3.connect(db)
    assert reader.execute("SELECT sum(x) FROM t").fetchone() == (3,)
    reader.close()
