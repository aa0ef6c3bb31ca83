"""The vehicle folder's file index: each upload's format and UTC time span, cached.

The index maps a file (by name, size and mtime) to its format and UTC time span, so finding the
days that hold data does not re-read every raw file on every run. It is stored as JSON. What a
format looks like and how its files are dated is the registry's business (``formats/registry.py``).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from datetime import UTC, date, datetime, timedelta
from functools import partial
from pathlib import Path
from zoneinfo import ZoneInfo

from pipelines import settings
from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.errors import IngestError
from pipelines.ingest.formats import registry
from pipelines.layout import upload_files
from pipelines.storage import atomic_write_text
from pipelines.workers import shared_pool

POOL_MIN_FILES = 32  # fewer new files are read in this process: starting workers would cost more
INDEX_VERSION = 2  # 2: spans are the bulk of the timestamps (frames.bulk_span)


@dataclass
class FileEntry:
    """One file of the vehicle folder as the index knows it."""

    name: str
    size: int
    mtime_ns: int
    format: str | None
    start_us: int | None = None
    end_us: int | None = None
    note: str | None = None  # why the format is unknown or the span could not be read


def list_files(vehicle_dir: Path) -> list[Path]:
    """Candidate files of a vehicle folder (recursively), sorted: the landing zone's uploads."""
    return upload_files(vehicle_dir)


def build_index(vehicle_dir: Path, config: VehicleConfig, index_path: Path | None = None) -> list[FileEntry]:
    """Index every file of the folder, reusing cached entries whose name, size and mtime match."""
    vehicle_dir = Path(vehicle_dir)
    cache: dict[str, dict] = {}
    if index_path is not None and Path(index_path).exists():
        try:
            data = json.loads(Path(index_path).read_text())
            if data.get("version") == INDEX_VERSION:
                cache = data.get("files", {})
        except (OSError, ValueError):
            cache = {}
    entries: list[FileEntry | None] = []
    todo: list[tuple[int, Path, str, int, int]] = []  # files to (re)read: slot, path, name, size, mtime
    for p in list_files(vehicle_dir):
        name = p.relative_to(vehicle_dir).as_posix()
        st = p.stat()
        c = cache.get(name)
        if c and c.get("size") == st.st_size and c.get("mtime_ns") == st.st_mtime_ns:
            entries.append(FileEntry(**c))
            continue
        todo.append((len(entries), p, name, st.st_size, st.st_mtime_ns))
        entries.append(None)
    changed = bool(todo)
    workers = settings.ingest_workers()
    job = partial(index_entry, vehicle_dir=vehicle_dir, tz=config.tz)
    cols = [list(c) for c in zip(*(t[1:] for t in todo), strict=True)] if todo else [[]] * 4
    if workers > 1 and len(todo) >= POOL_MIN_FILES:  # a backfill's first look: every upload is new
        read = shared_pool(workers).map(job, *cols, chunksize=8)
    else:
        read = map(job, *cols)
    for (slot, *_), e in zip(todo, read, strict=True):
        entries[slot] = e
    done = [e for e in entries if e is not None]
    # Rewrite the index only when it changed: a backfill reads it hundreds of times.
    if index_path is not None and (changed or len(cache) != len(done)):
        _write_json(Path(index_path), {"version": INDEX_VERSION, "files": {e.name: asdict(e) for e in done}})
    return done


# Data can only come from a real logger's clock: a span outside these years is garbage (a bit flip in
# a binary time base, a counter read as a timestamp), and Python's dates end at year 9999 anyway.
PLAUSIBLE_US = (
    int(datetime(1990, 1, 1, tzinfo=UTC).timestamp() * 1e6),
    int(datetime(2100, 1, 1, tzinfo=UTC).timestamp() * 1e6),
)


def plausible_span(start_us: int, end_us: int) -> bool:
    """Whether a file's UTC span lies within :data:`PLAUSIBLE_US` (and starts before it ends)."""
    return PLAUSIBLE_US[0] <= start_us <= end_us < PLAUSIBLE_US[1]


def index_entry(
    p: Path, name: str, size: int, mtime_ns: int, *, vehicle_dir: Path, tz: ZoneInfo
) -> FileEntry:
    """One file's index entry: its format (by content) and the UTC span of its data."""
    fmt, note = registry.sniff(p)
    e = FileEntry(name, size, mtime_ns, fmt, note=note)
    span = registry.get(fmt).span if fmt is not None else None
    if span is not None:
        try:
            e.start_us, e.end_us = span(p, vehicle_dir, tz)
        except Exception as exc:  # a broken file is reported at build time, not here
            e.note = exc.message if isinstance(exc, IngestError) else f"time span unreadable: {exc}"
        if e.start_us is not None and e.end_us is not None and not plausible_span(e.start_us, e.end_us):
            e.note = (
                f"timestamps out of range ({e.start_us / 1e6:.0f} to {e.end_us / 1e6:.0f} s since 1970): "
                "not a logger's clock"
            )
            e.start_us = e.end_us = None
    return e


def _write_json(path: Path, obj: dict) -> None:
    atomic_write_text(path, json.dumps(obj))


def day_bounds_us(day: date, tz: ZoneInfo) -> tuple[int, int]:
    """UTC µs of local midnight of ``day`` and of the next day."""
    start = datetime(day.year, day.month, day.day, tzinfo=tz)
    nxt = day + timedelta(days=1)
    end = datetime(nxt.year, nxt.month, nxt.day, tzinfo=tz)
    return int(start.timestamp() * 1_000_000), int(end.timestamp() * 1_000_000)


def local_days(start_us: int, end_us: int, tz: ZoneInfo) -> list[date]:
    """Local calendar days touched by a UTC span (µs, inclusive); none for a span no logger's clock
    gives (an index written before :func:`index_entry` checked spans may hold one)."""
    if not plausible_span(start_us, end_us):
        return []
    first = datetime.fromtimestamp(start_us / 1e6, tz).date()
    last = datetime.fromtimestamp(end_us / 1e6, tz).date()
    if (last - first).days > 366:  # a clock gone wild: the span is not trusted beyond its ends
        return [first, last]
    return [first + timedelta(days=i) for i in range((last - first).days + 1)]


def discover_days(vehicle_dir: Path, config: VehicleConfig, index_path: Path | None = None) -> list[date]:
    """The local days (in the vehicle's time zone) that hold data of a recognised data format."""
    days: set[date] = set()
    for e in build_index(vehicle_dir, config, index_path):
        if e.format in registry.DATA_FORMATS and e.start_us is not None and e.end_us is not None:
            if config.format is not None and e.format != config.format:
                continue
            days.update(local_days(e.start_us, e.end_us, config.tz))
    return sorted(days)
