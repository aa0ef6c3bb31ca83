"""Atomic file writes: a crash leaves the previous version or nothing, never a partial file.

Locally: a temporary file beside the target, fsync, rename. In an object store
(:class:`pipelines.objectstore.ObjectPath`): a local temporary file, then one PUT of the whole object.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import re
import shutil
import sqlite3
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from pipelines.objectstore import ObjectPath

# Every temporary file the pipeline writes is named ``.<target>.<pid>.<random>.tmp`` (atomic_path) or
# ``.<target>.tmp-<pid>`` (the warehouse copy): the pid says whether its writer can still rename it.
TEMP_NAME_RE = re.compile(r"^\..+\.(?:(?P<pid>\d+)\.[^.]+\.tmp|tmp-(?P<pid2>\d+))$")


@contextlib.contextmanager
def atomic_path(target: Path | ObjectPath) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success fsync it and rename it over ``target``.

    The temporary file lives in the target's folder so the rename stays on one file system
    (``os.replace`` is atomic only there). On error the temporary file is removed. For an object
    the temporary file is local and, on success, uploaded as the object in one PUT.
    """
    if isinstance(target, ObjectPath):
        with tempfile.TemporaryDirectory(prefix="ev-energy-put-") as folder:
            tmp = Path(folder) / target.name
            yield tmp
            target.upload(tmp)
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    # mkstemp creates the file 0600; published files must be readable as any other file would be.
    os.chmod(tmp, 0o666 & ~_umask())
    try:
        yield tmp
        with open(tmp, "rb+") as handle:
            os.fsync(handle.fileno())
        os.replace(tmp, target)
        _fsync_dir(target.parent)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(target: Path | ObjectPath, text: str) -> Path | ObjectPath:
    """Write ``text`` to ``target`` through :func:`atomic_path`; returns ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_text(text)
    return target


def temp_path(target: Path) -> Path:
    """The temporary name of a copy that will be renamed over ``target`` (``.<name>.tmp-<pid>``)."""
    return target.with_name(f".{target.name}.tmp-{os.getpid()}")


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (this process counts as alive)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def clean_temporaries(trees: Iterable[Path], folders: Iterable[Path] = ()) -> list[Path]:
    """Remove the temporary files that writers killed mid-write left behind; returns them.

    ``trees`` are searched recursively, ``folders`` only at their top level.

    A SIGKILL between the temporary file's creation and its rename leaves it behind (the rename never
    happened, so the target still holds its previous complete version). Only files named by
    :data:`TEMP_NAME_RE` whose writing process no longer exists are removed: a concurrent run's
    temporary file is about to be renamed and must stay. Missing folders are skipped.
    """
    places = [(Path(d), f) for d, _, f in (w for t in trees for w in os.walk(t))]
    for folder in folders:
        with contextlib.suppress(FileNotFoundError, NotADirectoryError):
            places.append((Path(folder), [e.name for e in os.scandir(folder) if e.is_file()]))
    removed = []
    for dirpath, files in places:
        for name in files:
            match = TEMP_NAME_RE.match(name)
            if match is None or process_alive(int(match["pid"] or match["pid2"])):
                continue
            path = dirpath / name
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


class LockTimeoutError(TimeoutError):
    """Another holder kept an advisory lock longer than the caller would wait."""


@contextlib.contextmanager
def file_lock(
    path: Path,
    timeout_s: float,
    what: str | None = None,
    holder: str = "writer",
    error: Callable[[str], Exception] = LockTimeoutError,
) -> Iterator[None]:
    """Hold an exclusive advisory ``flock`` on ``path`` (created if missing) for the block.

    Waits at most ``timeout_s`` and then raises ``error`` (default :class:`LockTimeoutError`) saying
    ``what`` (default the lock file) is held by another ``holder``; only waiting raises it, never the
    block. A flock belongs to the open file description, so two holders in one process exclude
    each other as two processes do; the kernel releases it when its holder dies, so a killed run
    never leaves a lock behind. It serialises processes of one host only.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except OSError as e:
                if e.errno not in (errno.EAGAIN, errno.EACCES) or time.monotonic() >= deadline:
                    raise error(f"{what or path} is held by another {holder} (lock {path})") from e
                time.sleep(0.05)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the flock


def no_lock(name: str) -> contextlib.AbstractContextManager[None]:
    """A lock factory that locks nothing: for a caller that is the only writer (a test, a one-off tool)."""
    del name
    return contextlib.nullcontext()


def staging_dir(root: Path) -> Path:
    """A new private folder under ``root`` named ``<pid>.<random>``, for :func:`clean_staging`."""
    root.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f"{os.getpid()}.", dir=root))


def clean_staging(root: Path) -> list[Path]:
    """Remove the staging folders under ``root`` (:func:`staging_dir`) whose process died; returns them."""
    removed = []
    with contextlib.suppress(FileNotFoundError):
        for entry in os.scandir(root):
            pid = entry.name.split(".", 1)[0]
            if entry.is_dir() and pid.isdigit() and not process_alive(int(pid)):
                shutil.rmtree(entry.path, ignore_errors=True)
                removed.append(Path(entry.path))
    return removed


class HeldSqliteFiles:
    """One idle connection to each of some SQLite files, held open so that other connections close cheaply.

    When the last connection to a database in WAL mode closes, SQLite checkpoints the log into the
    database and deletes it; the next connection creates it again. Dagster's SQLite storages open and
    close a connection for every event they store, so each of a one-day run's 300-odd events paid that
    checkpoint and the log's re-creation (fsyncs: 3-6 ms each on this machine's disk, about 3 s a run).
    A connection that has read once keeps the log open; SQLite then checkpoints on its own schedule
    (every 1 000 pages). It holds no transaction, so it blocks no reader or writer of any process.
    """

    def __init__(self) -> None:
        self._connections: dict[Path, sqlite3.Connection] = {}

    def hold(self, path: Path) -> None:
        """Hold ``path`` open, if it is an SQLite file not held yet (anything else is left alone)."""
        if path in self._connections or not path.is_file():
            return
        try:
            connection = sqlite3.connect(path, check_same_thread=False)
        except sqlite3.Error:
            return
        try:
            connection.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
        except sqlite3.Error:  # not a database: nothing to hold
            connection.close()
            return
        self._connections[path] = connection

    @property
    def held(self) -> list[Path]:
        return list(self._connections)

    def close(self) -> None:
        """Close every held connection (the last one to close checkpoints the log, as SQLite does)."""
        for connection in self._connections.values():
            with contextlib.suppress(sqlite3.Error):
                connection.close()
        self._connections.clear()

    def __enter__(self) -> HeldSqliteFiles:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(folder: Path) -> None:
    # The rename itself is durable only once the directory entry is flushed.
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
