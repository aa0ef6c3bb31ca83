"""ASAM MDF4 bus logs (e.g. CSS Electronics CANedge) through asammdf.

Raw CAN frames are the ``CAN_DataFrame.*`` channels of the bus-logging standard (ASAM MDF 4.1
bus logging); asammdf exposes the members of the composite channel by those names.
"""

from __future__ import annotations

import contextlib
import gc
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.frames import BusRead, FileTally, Frames, whole_file_chunk, whole_file_span


def _groups_with(mdf: Any, channel: str) -> set[int]:
    """Data group numbers holding ``channel``."""
    return {gp for gp, _ in mdf.channels_db.get(channel, ())}


def _group_frames(mdf: Any, gp: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(relative time s, id, dlc, 8-byte payloads) of one CAN_DataFrame data group."""
    ids = mdf.get("CAN_DataFrame.ID", group=gp)
    data = mdf.get("CAN_DataFrame.DataBytes", group=gp)
    has_len = gp in _groups_with(mdf, "CAN_DataFrame.DataLength")
    dlc_sig = mdf.get("CAN_DataFrame.DataLength", group=gp) if has_len else None
    t = np.asarray(ids.timestamps, dtype=np.float64)
    can_id = (np.asarray(ids.samples, dtype=np.uint64) & np.uint64(0x1FFFFFFF)).astype(
        np.uint32
    )  # bit 31: extended
    raw = np.asarray(data.samples)
    payload = np.zeros((len(t), 8), dtype=np.uint8)
    if raw.ndim == 2:
        w = min(8, raw.shape[1])
        payload[:, :w] = raw[:, :w].astype(np.uint8)
    else:  # variable-length byte strings
        for i, b in enumerate(raw):
            bb = bytes(b)[:8]
            payload[i, : len(bb)] = np.frombuffer(bb, np.uint8)
    dlc = np.asarray(dlc_sig.samples, dtype=np.uint8) if dlc_sig is not None else np.full(len(t), 8, np.uint8)
    return t, can_id, np.minimum(dlc, 8), payload


@contextlib.contextmanager
def _quiet_half_built() -> Iterator[None]:
    # When asammdf's MDF() raises on a damaged file, its half-built object fails once more in
    # __del__ and Python prints that traceback to stderr ("Exception ignored in"): the file is
    # already reported as unreadable, so that one message is dropped, every other one kept.
    hook = sys.unraisablehook

    def drop_asammdf_close(unraisable: sys.UnraisableHookArgs) -> None:
        if not (isinstance(unraisable.exc_value, AttributeError) and "MDF" in repr(unraisable.object)):
            hook(unraisable)

    sys.unraisablehook = drop_asammdf_close
    try:
        yield
    finally:
        sys.unraisablehook = hook


def read_mf4(
    path: Path, name: str, wanted: np.ndarray | None
) -> tuple[Frames, dict[str, int], list[IngestIssue]]:
    """Frames of an MF4 file with CAN bus logging channels; problems become issues."""
    from asammdf import MDF  # lazy: heavy import

    issues: list[IngestIssue] = []
    error = None
    with _quiet_half_built():
        try:
            mdf = MDF(str(path))
        except Exception as exc:
            error = str(exc)
        if error is not None:
            gc.collect()  # the half-built object sits in a reference cycle: collect it under the hook
    if error is not None:
        return (
            Frames.empty(),
            {"frames_read": 0},
            [IngestIssue(name, None, "error", f"not a readable MF4 file ({error})")],
        )
    try:
        groups = sorted(_groups_with(mdf, "CAN_DataFrame.ID") & _groups_with(mdf, "CAN_DataFrame.DataBytes"))
        if not groups:
            return (
                Frames.empty(),
                {"frames_read": 0},
                [
                    IngestIssue(
                        name,
                        None,
                        "error",
                        "MF4 file has no CAN bus logging channels (CAN_DataFrame.ID / .DataBytes); expected a raw CAN log",
                    )
                ],
            )
        # One CAN_DataFrame group per bus (CAN1, CAN2, ...) is common: each group is read on its
        # own, by group number, so IDs and payloads of different buses are never paired up.
        start = mdf.header.start_time.timestamp()
        parts = [_group_frames(mdf, gp) for gp in groups]
    finally:
        mdf.close()
    t = np.concatenate([p[0] for p in parts]) + start
    can_id = np.concatenate([p[1] for p in parts])
    dlc = np.concatenate([p[2] for p in parts])
    payload = np.concatenate([p[3] for p in parts])
    order = np.argsort(t, kind="stable")  # buses interleave in time; the day build wants one clock order
    t, can_id, dlc, payload = t[order], can_id[order], dlc[order], payload[order]
    fr = Frames(
        np.round(t * 1e6).astype(np.int64),
        can_id,
        dlc,
        payload,
        np.arange(1, len(t) + 1, dtype=np.int64),
        np.zeros(len(t), dtype=np.int16),
        [name],
    )
    if wanted is not None:
        fr = fr.take(np.isin(fr.can_id, wanted))
    return fr, {"frames_read": len(t)}, issues


def read(path: Path, name: str, wanted: np.ndarray | None = None, fast: bool = True) -> BusRead:
    """:func:`read_mf4` with the registry's reader arguments (one way to read: ``fast`` is moot)."""
    return read_mf4(path, name, wanted)


def chunks(path: Path, name: str, wanted: np.ndarray, tally: FileTally) -> Iterator[Frames]:
    """The file read whole, as one chunk of the streamed day build."""
    yield from whole_file_chunk(read_mf4(path, name, None), wanted, tally)


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """UTC span (µs) of the file's frames (read whole); no bus logging is an error, not no span."""
    name = path.relative_to(vehicle_dir).as_posix()
    return whole_file_span(name, read_mf4(path, name, None))


def recognise(path: Path, head: bytes, first_line: str) -> bool:
    """The MDF identification block (``UnFinMF``: a logger cut before finalising the file)."""
    return head.startswith(b"MDF     ") or head.startswith(b"UnFinMF")
