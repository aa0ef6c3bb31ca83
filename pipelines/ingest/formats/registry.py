"""Every raw format the pipeline reads, one entry each: how to recognise a file, date it and read it.

The file index (``discover``) and the day build (``build``, ``build_can``) reach the formats only
through this table; a format module knows nothing of either.

Kinds, and what ``read`` is for each:

- ``can``, a bus log of raw frames: ``read(path, name, wanted, fast) -> (Frames, counts, issues)``
  reads the whole file (``fast=False``: the simple reference parse), and
  ``chunks(path, name, wanted, tally) -> Iterator[Frames]`` gives the wanted frames chunk by chunk
  for the streamed day build, counting into a :class:`~pipelines.ingest.frames.FileTally`.
- ``samples``, a decoded log (one row per sample, the logger's cadence):
  ``read(path, name, vehicle_dir, tz) -> (DataFrame, counts, issues)``.
- ``side``, a file that serves the data files of the day (GPS fixes, the TUM sheet); ``read`` has
  the ``samples`` form, or is None where the side file is read by the format that needs it.

Everywhere ``name`` is the file's path relative to the vehicle folder (for messages) and nothing
raises on bad content: problems come back as issues. ``span(path, vehicle_dir, tz)`` is the UTC
span in µs of a file's data (``tz``: the vehicle's zone, for loggers with a local clock); it may
raise, and the index keeps the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any, Literal
from zoneinfo import ZoneInfo

import numpy as np
import polars as pl

from pipelines.ingest.formats import candump, leafspy, mf4, nmea, pythoncan, tum
from pipelines.ingest.formats.textio import read_head
from pipelines.ingest.frames import FileTally, Frames

Kind = Literal["can", "samples", "side"]
Recognise = Callable[[Path, bytes, str], "bool | str"]
Span = Callable[[Path, Path, ZoneInfo], "tuple[int | None, int | None]"]
Chunks = Callable[[Path, str, np.ndarray, FileTally], Iterator[Frames]]


@dataclass(frozen=True)
class Format:
    """One raw format.

    ``recognise(path, head, first_line)``: True if the file is of this format, False if not, or a
    refusal note (the file looks like this format but cannot be used, and nothing else will take
    it); ``head`` is the first 64 KiB of the content (gunzipped), ``first_line`` its first line.
    ``suffixes``: file name endings this format decides alone, before any content is read (a
    spreadsheet is a zip: its head says nothing). ``schema``: the columns ``read`` returns, where a
    day without any file of the format still needs them (the GPS columns).
    """

    name: str
    kind: Kind
    recognise: Recognise
    span: Span | None
    read: Callable[..., Any] | None
    chunks: Chunks | None = None
    suffixes: tuple[str, ...] = ()
    report_name: Callable[[str], str] = str  # the name in reports and metadata (Leaf Spy's holds the VIN)
    schema: dict[str, pl.DataType] | None = None


def _python_can(name: str, recognise: Recognise) -> Format:
    """ASC, BLF and TRC: one reader (python-can's), three formats."""
    return Format(
        name,
        "can",
        recognise,
        partial(pythoncan.span, fmt=name),
        partial(pythoncan.read, fmt=name),
        partial(pythoncan.chunks, fmt=name),
    )


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format("candump", "can", candump.recognise, candump.span, candump.read, candump.chunks),
        _python_can("asc", pythoncan.recognise_asc),
        _python_can("blf", pythoncan.recognise_blf),
        _python_can("trc", pythoncan.recognise_trc),
        Format("mf4", "can", mf4.recognise, mf4.span, mf4.read, mf4.chunks),
        Format(
            "leafspy",
            "samples",
            leafspy.recognise,
            leafspy.span,
            leafspy.read,
            report_name=leafspy.redact_name,
        ),
        Format("tum_i3", "samples", tum.recognise, tum.span, tum.read),
        Format("nmea", "side", nmea.recognise, nmea.span, nmea.read, schema=nmea.GPS_SCHEMA),
        # the sheet has no time of its own and is read by the trip files' reader
        Format("tum_overview", "side", tum.recognise_sheet, None, None, suffixes=(".xlsx",)),
    )
}
# Content checks run from the surest sign to the loosest: binary magics, then header lines, then
# line-shape statistics (a candump or NMEA text could otherwise claim a CSV with a few such lines).
SNIFF_ORDER = ("blf", "mf4", "tum_i3", "tum_overview", "leafspy", "asc", "trc", "candump", "nmea")
CAN_FORMATS = tuple(n for n, f in FORMATS.items() if f.kind == "can")
DATA_FORMATS = tuple(n for n, f in FORMATS.items() if f.kind != "side")
SIDE_FORMATS = tuple(n for n, f in FORMATS.items() if f.kind == "side")
UNRECOGNISED = (
    "unrecognised content; expected candump -L, NMEA, Vector ASC/BLF, PEAK TRC, MF4, "
    "Leaf Spy CSV or a TUM i3 trip file"
)


def get(name: str) -> Format:
    """The format called ``name``."""
    return FORMATS[name]


def sniff(path: Path) -> tuple[str | None, str | None]:
    """(format, note) of one file from its content; format None means unrecognised, and the note
    says what was found and what is expected."""
    path = Path(path)
    for name in SNIFF_ORDER:
        if path.suffix.lower() in FORMATS[name].suffixes:
            return _verdict(name, FORMATS[name].recognise(path, b"", ""))
    try:
        head = read_head(path)
    except OSError as exc:
        return None, f"cannot read ({exc})"
    if not head:
        return None, "empty file or unreadable gzip"
    text = head[:4096].decode("latin-1", "replace")
    first = text.splitlines()[0] if text else ""
    for name in SNIFF_ORDER:
        verdict = FORMATS[name].recognise(path, head, first)
        if verdict:
            return _verdict(name, verdict)
    return None, UNRECOGNISED


def _verdict(name: str, verdict: bool | str) -> tuple[str | None, str | None]:
    if isinstance(verdict, str):
        return None, verdict
    return (name, None) if verdict else (None, UNRECOGNISED)
