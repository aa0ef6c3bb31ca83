"""Recognise each file in a vehicle folder by its content and keep a cached file index.

The index maps a file (by name, size and mtime) to its format and UTC time span, so finding the
days that hold data does not re-read every raw file on every run. It is stored as JSON.
"""

from __future__ import annotations

import json
import re
import zlib
from dataclasses import asdict, dataclass
from datetime import date, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

from pipelines.ingest.candump import _LINE_RE, iter_text_chunks, sniff_candump
from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.errors import IngestError
from pipelines.ingest.nmea import sniff_nmea
from pipelines.ingest.tum import is_overview, is_tum_header
from pipelines.storage import atomic_write_text

CAN_FORMATS = ("candump", "asc", "blf", "trc", "mf4")
DATA_FORMATS = (*CAN_FORMATS, "leafspy", "tum_i3")
SIDE_FORMATS = ("nmea", "tum_overview")
INDEX_VERSION = 1
_IGNORED = {"vehicle.toml"}
_LEAFSPY_ROW = re.compile(rb"^\d{1,2}/\d{1,2}/\d{4} \d{1,2}:\d{2}:\d{2},")
_MIN_TS_US = 946_684_800 * 1_000_000  # 2000-01-01: earlier clocks are unset loggers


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


def read_head(path: Path, n: int = 65536) -> bytes:
    """The first ``n`` bytes of a file's content, gunzipped if needed (tolerates truncation)."""
    with open(path, "rb") as fh:
        raw = fh.read(n)
    if raw[:2] == b"\x1f\x8b":
        try:
            return zlib.decompressobj(wbits=47).decompress(raw, n)
        except zlib.error:
            return b""
    return raw


def sniff(path: Path) -> tuple[str | None, str | None]:
    """(format, note) of one file from its content; format None means unrecognised."""
    if path.suffix.lower() == ".xlsx":
        return (
            ("tum_overview", None)
            if is_overview(path)
            else (None, "a spreadsheet that is not the TUM overview")
        )
    try:
        head = read_head(path)
    except OSError as exc:
        return None, f"cannot read ({exc})"
    if not head:
        return None, "empty file or unreadable gzip"
    if head.startswith(b"LOGG"):
        return "blf", None
    if head.startswith(b"MDF     ") or head.startswith(b"UnFinMF"):
        return "mf4", None
    text = head[:4096].decode("latin-1", "replace")
    first = text.splitlines()[0] if text else ""
    if is_tum_header(first):
        return "tum_i3", None
    if first.startswith("Trip,Date,"):
        return "tum_overview", None
    if first.startswith("Date/Time,Lat,Long") or _LEAFSPY_ROW.match(head):
        return "leafspy", None
    low = text.lower()
    if "begin triggerblock" in low or (low.startswith("date ") and "base hex" in low):
        return "asc", None
    if first.startswith(";$FILEVERSION") or (first.startswith(";") and "PCAN" in text[:2048]):
        return "trc", None
    kind = sniff_candump(head)
    if kind == "candump":
        return "candump", None
    if kind == "candump_screen":
        return None, (
            "plain candump screen output ('can0  1DB   [8]  ...') has no timestamps; "
            "expected 'candump -L' lines like '(1357045200.123456) can0 1DB#...'"
        )
    if sniff_nmea(head):
        return "nmea", None
    return None, (
        "unrecognised content; expected candump -L, NMEA, Vector ASC/BLF, PEAK TRC, MF4, "
        "Leaf Spy CSV or a TUM i3 trip file"
    )


def candump_span(path: Path) -> tuple[int | None, int | None]:
    """Min and max timestamp (µs) of the first and last frame of each text chunk (decompress only)."""
    lo: int | None = None
    hi: int | None = None
    for chunk, _ in iter_text_chunks(path):
        lines = chunk.split(b"\n", 64)[:64] + chunk[-8192:].split(b"\n")[-64:]
        for ln in lines:
            m = _LINE_RE.match(ln)
            if m:
                ts = int(m.group(1)) * 1_000_000 + int(m.group(2)[:6].ljust(6, b"0"))
                if ts < _MIN_TS_US:
                    continue
                lo = ts if lo is None else min(lo, ts)
                hi = ts if hi is None else max(hi, ts)
    return lo, hi


def file_span(
    path: Path, fmt: str, vehicle_dir: Path, config: VehicleConfig
) -> tuple[int | None, int | None]:
    """UTC span (µs) of a data file of a known format."""
    from pipelines.ingest import readers  # late import: readers import this module

    if fmt == "candump":
        return candump_span(path)
    return readers.span_of(path, fmt, vehicle_dir, config)


def list_files(vehicle_dir: Path) -> list[Path]:
    """Candidate files of a vehicle folder (recursively), sorted, hidden files and config left out."""
    out = []
    for p in sorted(Path(vehicle_dir).rglob("*")):
        rel = p.relative_to(vehicle_dir)
        if not p.is_file() or any(part.startswith(".") for part in rel.parts) or p.name in _IGNORED:
            continue
        if p.suffix.lower() in (".dbc", ".json", ".md", ".toml"):
            continue
        out.append(p)
    return out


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
    entries: list[FileEntry] = []
    changed = False
    for p in list_files(vehicle_dir):
        name = p.relative_to(vehicle_dir).as_posix()
        st = p.stat()
        c = cache.get(name)
        if c and c.get("size") == st.st_size and c.get("mtime_ns") == st.st_mtime_ns:
            entries.append(FileEntry(**c))
            continue
        changed = True
        fmt, note = sniff(p)
        e = FileEntry(name, st.st_size, st.st_mtime_ns, fmt, note=note)
        if fmt in DATA_FORMATS or fmt == "nmea":
            try:
                e.start_us, e.end_us = file_span(p, fmt, vehicle_dir, config)
            except Exception as exc:  # a broken file is reported at build time, not here
                e.note = exc.message if isinstance(exc, IngestError) else f"time span unreadable: {exc}"
        entries.append(e)
    # Rewrite the index only when it changed: a backfill reads it hundreds of times.
    if index_path is not None and (changed or len(cache) != len(entries)):
        _write_json(
            Path(index_path), {"version": INDEX_VERSION, "files": {e.name: asdict(e) for e in entries}}
        )
    return entries


def _write_json(path: Path, obj: dict) -> None:
    atomic_write_text(path, json.dumps(obj))


def day_bounds_us(day: date, tz: ZoneInfo) -> tuple[int, int]:
    """UTC µs of local midnight of ``day`` and of the next day."""
    start = datetime(day.year, day.month, day.day, tzinfo=tz)
    nxt = day + timedelta(days=1)
    end = datetime(nxt.year, nxt.month, nxt.day, tzinfo=tz)
    return int(start.timestamp() * 1_000_000), int(end.timestamp() * 1_000_000)


def local_days(start_us: int, end_us: int, tz: ZoneInfo) -> list[date]:
    """Local calendar days touched by a UTC span (µs, inclusive)."""
    first = datetime.fromtimestamp(start_us / 1e6, tz).date()
    last = datetime.fromtimestamp(end_us / 1e6, tz).date()
    if (last - first).days > 366:  # a clock gone wild: the span is not trusted beyond its ends
        return [first, last]
    return [first + timedelta(days=i) for i in range((last - first).days + 1)]


def discover_days(vehicle_dir: Path, config: VehicleConfig, index_path: Path | None = None) -> list[date]:
    """The local days (in the vehicle's time zone) that hold data of a recognised data format."""
    days: set[date] = set()
    for e in build_index(vehicle_dir, config, index_path):
        if e.format in DATA_FORMATS and e.start_us is not None and e.end_us is not None:
            if config.format is not None and e.format != config.format:
                continue
            days.update(local_days(e.start_us, e.end_us, config.tz))
    return sorted(days)
