"""Vector ASC and BLF, PEAK TRC through python-can's readers.

python-can yields one Message object per frame, so this path is per-frame Python (these formats
are what desktop tools export, far smaller than a logger's day of candump). Timestamps that are
relative to the file's start (ASC with a header date python-can does not parse, TRC 1.x) get the
header's start time added; a file with no absolute clock is refused.
"""

from __future__ import annotations

import contextlib
import logging
import re
from collections.abc import Iterator
from datetime import UTC, datetime
from email.utils import parsedate_to_datetime
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.frames import BusRead, FileTally, Frames, whole_file_chunk, whole_file_span

_ABSOLUTE_MIN_S = 946_684_800  # 2000-01-01: smaller timestamps are offsets from the file's start
_ASC_DATE_FORMATS = (
    "%a %b %d %I:%M:%S.%f %p %Y",
    "%a %b %d %H:%M:%S.%f %Y",
    "%a %b %d %I:%M:%S %p %Y",
    "%a %b %d %H:%M:%S %Y",
)


def asc_header_start(path: Path) -> datetime | None:
    """The ``date ...`` line of an ASC header as an aware datetime (naive ones read as UTC)."""
    with open(path, encoding="latin-1", errors="replace") as fh:
        for _, line in zip(range(20), fh, strict=False):
            if line.lower().startswith("date "):
                text = line[5:].strip()
                try:
                    dt = parsedate_to_datetime(text)  # RFC 2822: "Thu, 09 Nov 2023 20:29:27 GMT"
                    return dt if dt.tzinfo else dt.replace(tzinfo=UTC)
                except (TypeError, ValueError):
                    pass
                for fmt in _ASC_DATE_FORMATS:
                    try:
                        return datetime.strptime(text, fmt).replace(tzinfo=UTC)
                    except ValueError:
                        continue
    return None


def trc_header_start(path: Path) -> datetime | None:
    """``;$STARTTIME=<days since 1899-12-30>`` of a PEAK TRC header."""
    with open(path, encoding="latin-1", errors="replace") as fh:
        for _, line in zip(range(40), fh, strict=False):
            m = re.match(r";\$STARTTIME=([\d.]+)", line.strip())
            if m:
                days = float(m.group(1))
                return datetime.fromtimestamp((days - 25569.0) * 86400.0, UTC)
    return None


class _Skipped(logging.Handler):
    """Counts the lines python-can's reader logs as unparseable (it skips them and logs each one)."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        self.count += 1


@contextlib.contextmanager
def _counted_skips(fmt: str) -> Iterator[_Skipped]:
    # python-can logs every damaged TRC line whole at WARNING: a damaged 8 MB line went to the
    # terminal. The lines are counted into one issue instead, and the records stop here.
    logger = logging.getLogger(f"can.io.{fmt}")
    handler, propagate = _Skipped(), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield handler
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def read_pythoncan(
    path: Path, name: str, fmt: str, wanted: np.ndarray | None
) -> tuple[Frames, dict[str, int], list[IngestIssue]]:
    """Frames of an ASC, BLF or TRC file; problems become issues."""
    import can  # lazy: slow import

    reader_cls = {"asc": can.ASCReader, "blf": can.BLFReader, "trc": can.TRCReader}[fmt]
    issues: list[IngestIssue] = []
    ts, ids, dlc, data, lines = [], [], [], [], []
    n = skipped = 0
    with _counted_skips(fmt) as skips:
        try:
            reader = (
                reader_cls(str(path), relative_timestamp=False) if fmt == "asc" else reader_cls(str(path))
            )
            for msg in reader:
                n += 1
                if msg.is_error_frame or msg.is_remote_frame or msg.is_fd:
                    skipped += 1
                    continue
                ts.append(msg.timestamp)
                ids.append(msg.arbitration_id)
                payload = bytes(msg.data[:8])
                dlc.append(len(payload))
                data.append(payload.ljust(8, b"\0"))
                lines.append(n)
        except Exception as exc:  # python-can raises many kinds on damaged files
            issues.append(
                IngestIssue(
                    name,
                    None,
                    "warning" if ts else "error",
                    f"{fmt.upper()} reader stopped after {n} frames: {exc}",
                )
            )
    if skips.count:
        issues.append(
            IngestIssue(
                name, None, "warning", f"{skips.count} line(s) are not {fmt.upper()} records and were skipped"
            )
        )
    t = np.array(ts, dtype=np.float64)
    if len(t) and np.nanmax(t) < _ABSOLUTE_MIN_S:
        start = asc_header_start(path) if fmt == "asc" else trc_header_start(path) if fmt == "trc" else None
        if start is None:
            issues.append(
                IngestIssue(
                    name,
                    None,
                    "error",
                    "timestamps are relative and the header has no start date; expected an absolute clock",
                )
            )
            return Frames.empty(), {"frames_read": len(t), "corrupt_line": 0}, issues
        t = t + start.timestamp()
    fr = Frames(
        np.round(t * 1e6).astype(np.int64),
        np.array(ids, dtype=np.uint32),
        np.array(dlc, dtype=np.uint8),
        np.frombuffer(b"".join(data), dtype=np.uint8).reshape(-1, 8) if data else np.zeros((0, 8), np.uint8),
        np.array(lines, dtype=np.int64),
        np.zeros(len(t), dtype=np.int16),
        [name],
    )
    if wanted is not None:
        fr = fr.take(np.isin(fr.can_id, wanted))
    return fr, {"frames_read": len(t), "corrupt_line": 0}, issues


def read(path: Path, name: str, wanted: np.ndarray | None = None, fast: bool = True, *, fmt: str) -> BusRead:
    """:func:`read_pythoncan` with the registry's reader arguments (``fast`` is moot)."""
    return read_pythoncan(path, name, fmt, wanted)


def chunks(path: Path, name: str, wanted: np.ndarray, tally: FileTally, *, fmt: str) -> Iterator[Frames]:
    """The file read whole, as one chunk of the streamed day build."""
    yield from whole_file_chunk(read_pythoncan(path, name, fmt, None), wanted, tally)


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo, *, fmt: str) -> tuple[int | None, int | None]:
    """UTC span (µs) of the file's frames (read whole); no absolute clock is an error, not no span."""
    name = path.relative_to(vehicle_dir).as_posix()
    return whole_file_span(name, read_pythoncan(path, name, fmt, None))


def recognise_blf(path: Path, head: bytes, first_line: str) -> bool:
    """The BLF file signature."""
    return head.startswith(b"LOGG")


def recognise_asc(path: Path, head: bytes, first_line: str) -> bool:
    """A Vector ASC header: a trigger block, or the ``date`` line with ``base hex``."""
    low = head[:4096].decode("latin-1", "replace").lower()
    return "begin triggerblock" in low or (low.startswith("date ") and "base hex" in low)


def recognise_trc(path: Path, head: bytes, first_line: str) -> bool:
    """A PEAK TRC header (``;$FILEVERSION``, or a comment block naming PCAN for TRC 1.x)."""
    return first_line.startswith(";$FILEVERSION") or (
        first_line.startswith(";") and "PCAN" in head[:2048].decode("latin-1", "replace")
    )
