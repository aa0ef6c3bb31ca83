"""One entry point per raw format: read a file into frames (bus logs) or samples (decoded logs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.errors import IngestError, IngestIssue
from pipelines.ingest.frames import Frames


def read_bus_log(
    path: Path, name: str, fmt: str, wanted: np.ndarray | None
) -> tuple[Frames, dict[str, int], list[IngestIssue]]:
    """Frames of a bus log (candump, asc, blf, trc, mf4) and counts ``frames_read``, ``corrupt_line``."""
    if fmt == "candump":
        from pipelines.ingest.candump import read_candump

        fr, st, issues = read_candump(path, name, wanted)
        return fr, {"frames_read": st.frames, "corrupt_line": st.corrupt}, issues
    if fmt == "mf4":
        from pipelines.ingest.mf4 import read_mf4

        return read_mf4(path, name, wanted)
    from pipelines.ingest.pythoncan import read_pythoncan

    return read_pythoncan(path, name, fmt, wanted)


def span_of(path: Path, fmt: str, vehicle_dir: Path, config: VehicleConfig) -> tuple[int | None, int | None]:
    """UTC span in µs of a file of a known format other than candump (read in full; files are small)."""
    name = path.relative_to(vehicle_dir).as_posix()
    if fmt == "nmea":
        from pipelines.ingest.nmea import read_nmea

        df, _, _ = read_nmea(path, name)
        return _minmax(df["ts_us"]) if df.height else (None, None)
    if fmt in ("asc", "blf", "trc", "mf4"):
        fr, _, issues = read_bus_log(path, name, fmt, None)
        errors = [i.message for i in issues if i.severity == "error"]
        if not len(fr) and errors:
            # Raised so the index keeps why the file has no span, and the day build can say so.
            raise IngestError(name, "; ".join(errors))
        return (int(fr.ts_us.min()), int(fr.ts_us.max())) if len(fr) else (None, None)
    if fmt == "leafspy":
        from pipelines.ingest.leafspy import read_leafspy

        df, _, _ = read_leafspy(path, name, config.tz)
        return _minmax(df["ts_us"]) if df.height else (None, None)
    if fmt == "tum_i3":
        from pipelines.ingest.tum_source import tum_span

        return tum_span(path, vehicle_dir)
    return None, None


def _minmax(s: pl.Series) -> tuple[int | None, int | None]:
    return int(s.min()), int(s.max())  # type: ignore[arg-type]
