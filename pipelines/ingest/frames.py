"""Raw CAN frames of one or more files as columns (the common form of every bus-log reader).

Also what every bus-log format hands the day build besides its frames (:class:`FileTally`), and
the two ways a format that reads a whole file at once serves the index and the streamed day build.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field

import numpy as np

from pipelines.ingest.errors import IngestError, IngestIssue


@dataclass
class Frames:
    """Frames as parallel arrays: ``ts_us`` int64 (UTC epoch µs), ``can_id`` uint32, ``dlc`` uint8,
    ``data`` (N, 8) uint8 zero-padded, ``line`` int64 (1-based line or record number in its file)
    and ``file_idx`` int16 (index into ``files``)."""

    ts_us: np.ndarray
    can_id: np.ndarray
    dlc: np.ndarray
    data: np.ndarray
    line: np.ndarray
    file_idx: np.ndarray
    files: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.ts_us)

    @staticmethod
    def empty() -> Frames:
        """No frames."""
        return Frames(
            np.zeros(0, np.int64),
            np.zeros(0, np.uint32),
            np.zeros(0, np.uint8),
            np.zeros((0, 8), np.uint8),
            np.zeros(0, np.int64),
            np.zeros(0, np.int16),
        )

    def take(self, idx: np.ndarray | slice) -> Frames:
        """Subset by index, boolean mask or slice (a slice gives views, no copies)."""
        return Frames(
            self.ts_us[idx],
            self.can_id[idx],
            self.dlc[idx],
            self.data[idx],
            self.line[idx],
            self.file_idx[idx],
            self.files,
        )

    @staticmethod
    def concat(parts: list[Frames]) -> Frames:
        """Concatenate frames of several files; ``file_idx`` is renumbered into one ``files`` list."""
        if not parts:
            return Frames.empty()
        files: list[str] = []
        idx = []
        for p in parts:
            remap = np.array([len(files) + i for i in range(len(p.files))] or [0], dtype=np.int16)
            files.extend(p.files)
            idx.append(remap[p.file_idx] if len(p) else p.file_idx)
        return Frames(
            np.concatenate([p.ts_us for p in parts]),
            np.concatenate([p.can_id for p in parts]),
            np.concatenate([p.dlc for p in parts]),
            np.concatenate([p.data for p in parts]),
            np.concatenate([p.line for p in parts]),
            np.concatenate(idx),
            files,
        )


def sort_dedupe(fr: Frames) -> tuple[Frames, int]:
    """Sort by (time, id, payload) and drop exact duplicates; returns the frames and the number dropped."""
    if len(fr) == 0:
        return fr, 0
    word = np.ascontiguousarray(fr.data).view(">u8").ravel()
    # Loggers write in time order: sort only if needed. Equal timestamps need the sort too, or two
    # copies of a frame with another frame of the same time between them would not be adjacent.
    if not np.all(fr.ts_us[1:] > fr.ts_us[:-1]):
        order = np.lexsort((word, fr.can_id, fr.ts_us))
        fr = fr.take(order)
        word = word[order]
    dup = np.r_[
        False, (fr.ts_us[1:] == fr.ts_us[:-1]) & (fr.can_id[1:] == fr.can_id[:-1]) & (word[1:] == word[:-1])
    ]
    n = int(dup.sum())
    return (fr.take(~dup) if n else fr), n


def clock_jumps_back(ts_us: np.ndarray, tolerance_us: int = 1_000_000) -> tuple[np.ndarray, np.ndarray]:
    """Frames (in file order) that lie before the latest time already seen by more than the tolerance.

    Returns (mask of frames to drop, indices where a backward jump starts). Small jitter within the
    tolerance is fixed by sorting; a clock that jumps back further would mix two periods, so the
    frames until the clock catches up are dropped and reported.
    """
    if len(ts_us) == 0:
        return np.zeros(0, bool), np.zeros(0, np.int64)
    running = np.maximum.accumulate(ts_us)
    behind = ts_us < running - tolerance_us
    starts = np.flatnonzero(behind & ~np.r_[False, behind[:-1]])
    return behind, starts


def id_counts(can_id: np.ndarray) -> dict[int, int]:
    """Frames per CAN id (what a "wrong car?" message names)."""
    ids, n = np.unique(can_id, return_counts=True)
    return dict(zip(ids.tolist(), n.tolist(), strict=True))


@dataclass
class FileTally:
    """What reading one bus-log file counted, filled in as its chunks are read: frames read, corrupt
    lines, every frame's id (wanted or not) and the reader's issues."""

    frames_read: int = 0
    corrupt_line: int = 0
    id_counts: dict[int, int] = field(default_factory=dict)
    issues: list[IngestIssue] = field(default_factory=list)


BusRead = tuple[Frames, dict[str, int], list[IngestIssue]]  # frames, counts, issues of one whole file


def whole_file_chunk(read: BusRead, wanted: np.ndarray, tally: FileTally) -> Iterator[Frames]:
    """A bus log read whole (``wanted=None``) as the one chunk of the streamed day build.

    Desktop-tool exports are small, so their formats read the whole file and stream it as one chunk
    of the wanted frames; the counts describe every frame of the file.
    """
    fr_all, counts, issues = read
    tally.issues.extend(issues)
    tally.frames_read = counts.get("frames_read", 0)
    tally.corrupt_line = counts.get("corrupt_line", 0)
    tally.id_counts = id_counts(fr_all.can_id) if len(fr_all) else {}
    yield fr_all.take(np.isin(fr_all.can_id, wanted))


BULK_GAP_US = 86_400 * 1_000_000  # timestamps more than a day apart belong to different clocks' runs
BULK_MIN_SHARE = 0.1


def index_in(ts: np.ndarray, secs: np.ndarray) -> np.ndarray:
    """Index into ``secs`` (sorted, unique) of each value of ``ts``, -1 where it has none: a left
    join by second as a lookup (the numpy paths of the CAN day and the NMEA fixes)."""
    if not len(secs):
        return np.full(len(ts), -1)
    at = np.minimum(np.searchsorted(secs, ts), len(secs) - 1)
    return np.where(secs[at] == ts, at, -1)


def bulk_span(ts_us: Iterable[int] | np.ndarray) -> tuple[int | None, int | None]:
    """The span of the bulk of a file's timestamps, robust to outliers (a clock jump of days or years, one
    early timestamp on a garbled line).

    The sorted timestamps are cut where two neighbours are more than a day apart; runs holding at least
    10 % of them (and always the largest) make the span. A single outlier never stretches a file over
    days it has no data for; the day build keeps only rows inside the day, so such rows are dropped.
    """
    t = np.sort(np.asarray(list(ts_us) if not isinstance(ts_us, np.ndarray) else ts_us, dtype=np.int64))
    if not len(t):
        return None, None
    cuts = np.flatnonzero(np.diff(t) > BULK_GAP_US) + 1
    runs = np.split(t, cuts)
    sizes = np.array([len(r) for r in runs])
    keep = (sizes >= BULK_MIN_SHARE * len(t)) | (sizes == sizes.max())
    kept = [r for r, k in zip(runs, keep, strict=True) if k]
    return int(kept[0][0]), int(kept[-1][-1])


def whole_file_span(name: str, read: BusRead) -> tuple[int | None, int | None]:
    """UTC span (µs) of a bus log read whole.

    Raises :class:`IngestError` with the reader's errors when it gave no frame, so the index keeps
    why the file has no span and the day build can refuse it with that reason.
    """
    fr, _, issues = read
    errors = [i.message for i in issues if i.severity == "error"]
    if not len(fr) and errors:
        raise IngestError(name, "; ".join(errors))
    return bulk_span(fr.ts_us) if len(fr) else (None, None)
