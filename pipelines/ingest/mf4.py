"""ASAM MDF4 bus logs (e.g. CSS Electronics CANedge) through asammdf.

Raw CAN frames are the ``CAN_DataFrame.*`` channels of the bus-logging standard (ASAM MDF 4.1
bus logging); asammdf exposes the members of the composite channel by those names.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.frames import Frames


def read_mf4(
    path: Path, name: str, wanted: np.ndarray | None
) -> tuple[Frames, dict[str, int], list[IngestIssue]]:
    """Frames of an MF4 file with CAN bus logging channels; problems become issues."""
    from asammdf import MDF  # lazy: heavy import

    issues: list[IngestIssue] = []
    try:
        mdf = MDF(str(path))
    except Exception as exc:
        return (
            Frames.empty(),
            {"frames_read": 0},
            [IngestIssue(name, None, "error", f"not a readable MF4 file ({exc})")],
        )
    try:
        names = set(mdf.channels_db)
        need = ("CAN_DataFrame.ID", "CAN_DataFrame.DataBytes")
        if not all(n in names for n in need):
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
        ids = mdf.get("CAN_DataFrame.ID")
        data = mdf.get("CAN_DataFrame.DataBytes")
        start = mdf.header.start_time.timestamp()
        dlc_sig = mdf.get("CAN_DataFrame.DataLength") if "CAN_DataFrame.DataLength" in names else None
    finally:
        mdf.close()
    t = np.asarray(ids.timestamps, dtype=np.float64) + start
    can_id = np.asarray(ids.samples, dtype=np.uint64) & np.uint64(0x1FFFFFFF)  # bit 31 flags extended ids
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
    fr = Frames(
        np.round(t * 1e6).astype(np.int64),
        can_id.astype(np.uint32),
        np.minimum(dlc, 8),
        payload,
        np.arange(1, len(t) + 1, dtype=np.int64),
        np.zeros(len(t), dtype=np.int16),
        [name],
    )
    if wanted is not None:
        fr = fr.take(np.isin(fr.can_id, wanted))
    return fr, {"frames_read": len(t)}, issues
