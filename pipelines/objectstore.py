"""One filesystem layer for the lake and ``published/``: a local folder, or an ``s3://bucket/prefix``.

``EV_ENERGY_HOME`` names either. A local path stays a :class:`pathlib.Path` and every write goes
through ``pipelines.storage`` as before (temporary file, fsync, rename). An ``s3://`` URI becomes an
:class:`ObjectPath`: the few :class:`~pathlib.Path` methods the pipeline calls on lake and published
files (``/``, ``name``, ``exists``, ``glob``, ``read_text``, ``open``, ``unlink``, ...), backed by one
fsspec filesystem (``s3fs``). A write is one PUT of the whole object, which S3 makes visible whole or
not at all, so it is atomic per object as the local rename is per file.

fsspec rather than pyarrow's ``FileSystem.from_uri``: DuckDB 2.0 reads object storage offline only
through ``con.register_filesystem`` with an fsspec filesystem (httpfs is a download), and pyarrow
takes the same fsspec object wherever it takes a filesystem, so one object serves both.

The parts of HOME that must stay on a POSIX disk (the DuckDB build and published files, the ingest
file index, run logs, the default Dagster instance) live in :attr:`ObjectPath.local`
(``EV_ENERGY_WAREHOUSE``) when HOME is remote; ``pipelines.layout.HomeLayout`` routes them there.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from pathlib import Path, PurePosixPath
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    import duckdb

SCHEMES = ("s3",)


def is_uri(value: str | os.PathLike[str]) -> bool:
    """Whether ``value`` names an object store (``s3://...``) rather than a local path."""
    return isinstance(value, str) and value.split("://", 1)[0] in SCHEMES and "://" in value


class ObjectPath:
    """A key in an object store, spelt ``s3://bucket/key``, with the Path methods the pipeline uses.

    ``local``: the local folder that holds the non-object parts of a remote HOME (only meaningful on
    the HOME itself; children do not need it). ``endpoint``: the S3 endpoint URL (None: AWS's own).
    """

    __slots__ = ("endpoint", "local", "uri")

    def __init__(self, uri: str, *, local: Path | None = None, endpoint: str | None = None) -> None:
        scheme, _, rest = uri.partition("://")
        rest = rest.strip("/")
        if scheme not in SCHEMES or not rest or "//" in rest:
            raise ValueError(f"not an object-store URI: {uri!r} (expected s3://bucket/prefix)")
        self.uri = f"{scheme}://{rest}"
        self.local = local
        self.endpoint = endpoint

    # -- the path's shape
    @property
    def key(self) -> str:
        """``bucket/key``, as fsspec names it."""
        return self.uri.split("://", 1)[1]

    @property
    def bucket(self) -> str:
        return self.key.split("/", 1)[0]

    @property
    def name(self) -> str:
        return PurePosixPath(self.key).name

    @property
    def suffix(self) -> str:
        return PurePosixPath(self.key).suffix

    @property
    def parent(self) -> ObjectPath:
        parent = PurePosixPath(self.key).parent
        return self._at(str(parent)) if "/" in self.key else self

    def with_name(self, name: str) -> ObjectPath:
        return self._at(str(PurePosixPath(self.key).with_name(name)))

    def __truediv__(self, part: str | os.PathLike[str]) -> ObjectPath:
        return self._at(f"{self.key}/{os.fspath(part).strip('/')}")

    def resolve(self) -> ObjectPath:
        return self

    def expanduser(self) -> ObjectPath:
        return self

    def _at(self, key: str) -> ObjectPath:
        return ObjectPath(f"{self.uri.split('://', 1)[0]}://{key}", endpoint=self.endpoint)

    def __str__(self) -> str:
        return self.uri

    def __repr__(self) -> str:
        return f"ObjectPath({self.uri!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ObjectPath) and other.uri == self.uri

    def __hash__(self) -> int:
        return hash(self.uri)

    def __lt__(self, other: ObjectPath) -> bool:
        return self.uri < other.uri

    # -- reading and writing
    @property
    def fs(self) -> Any:
        return filesystem(self.endpoint)

    def exists(self) -> bool:
        return bool(self.fs.exists(self.key))

    def is_file(self) -> bool:
        return bool(self.fs.isfile(self.key))

    def is_dir(self) -> bool:
        """Whether any object lies under this prefix (object stores have no empty folders)."""
        return bool(self.fs.isdir(self.key))

    def stat(self) -> os.stat_result:
        """Size and modification time (``st_size``, ``st_mtime``); FileNotFoundError when absent."""
        info = self.fs.info(self.key)
        modified = info.get("LastModified")
        mtime = modified.timestamp() if modified is not None else 0.0
        size = int(info.get("size") or 0)
        return os.stat_result((0o100644, 0, 0, 1, 0, 0, size, mtime, mtime, mtime))

    def read_bytes(self) -> bytes:
        return self.fs.cat_file(self.key)

    def read_text(self, encoding: str = "utf-8") -> str:
        return self.read_bytes().decode(encoding)

    def write_bytes(self, data: bytes) -> int:
        """One PUT of the whole object: readers see the old object or the new one, never a part."""
        self.fs.pipe_file(self.key, data)
        return len(data)

    def write_text(self, text: str, encoding: str = "utf-8") -> int:
        return self.write_bytes(text.encode(encoding))

    def upload(self, local_file: Path) -> None:
        """Put a finished local file as this object (one PUT up to 100 MB, else a multipart upload,
        which S3 also makes visible only once complete)."""
        self.fs.put_file(str(local_file), self.key)

    def open(self, mode: str = "rb") -> IO[Any]:
        if "r" not in mode:
            raise ValueError("ObjectPath.open reads only; write through pipelines.storage.atomic_path")
        return self.fs.open(self.key, mode)

    def unlink(self, missing_ok: bool = False) -> None:
        if not self.exists():
            if missing_ok:
                return
            raise FileNotFoundError(self.uri)
        self.fs.rm_file(self.key)

    def mkdir(self, parents: bool = False, exist_ok: bool = False) -> None:
        """Nothing to do: a prefix exists as soon as an object lies under it."""

    def glob(self, pattern: str) -> Iterator[ObjectPath]:
        """The objects under this prefix matching ``pattern`` (``**`` for any depth), sorted."""
        for key in sorted(self.fs.glob(f"{self.key}/{pattern}")):
            yield self._at(key)


@functools.cache
def _filesystem(endpoint: str | None, pid: int) -> Any:
    # Imported late: s3fs and its botocore take about a second to import and only a remote HOME needs them.
    import s3fs

    # No listings cache: another process (a Celery worker, the next run) writes the same prefixes, and
    # a cached listing would miss its objects. One instance per process: aiobotocore sessions do not
    # survive a fork.
    return s3fs.S3FileSystem(
        endpoint_url=endpoint, use_listings_cache=False, skip_instance_cache=True, asynchronous=False
    )


def filesystem(endpoint: str | None) -> Any:
    """The fsspec S3 filesystem for ``endpoint`` (credentials from the standard AWS variables)."""
    return _filesystem(endpoint, os.getpid())


def register(con: duckdb.DuckDBPyConnection, root: Path | ObjectPath) -> None:
    """Let ``con`` read ``s3://`` paths under ``root`` through fsspec (nothing to do for a local root).

    DuckDB 2.0 cannot install httpfs offline; ``register_filesystem`` reads through the same s3fs
    filesystem the pipeline writes with. Registering twice on one connection is refused, so it is done once.
    """
    if not isinstance(root, ObjectPath):
        return
    fs = root.fs
    if not set(fs.protocol) & set(con.list_filesystems()):
        con.register_filesystem(fs)
