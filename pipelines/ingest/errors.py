"""Issues found while ingesting: bad input is reported, never raised out of a run.

Also :class:`DayLog`, what a day's build gathers besides its rows: the issues and the counts the
partition's report is made of.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import Literal

Severity = Literal["warning", "error"]


@dataclass(frozen=True)
class IngestIssue:
    """One problem with one of the user's files.

    ``file`` is the name relative to the vehicle folder (never an absolute path, never a VIN);
    ``line`` is 1-based where the problem sits on a line, else None.
    """

    file: str
    line: int | None
    severity: Severity
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line is not None else self.file
        return f"{self.severity}: {where}: {self.message}"


class IngestError(Exception):
    """Raised inside readers for a problem that makes a whole file (or day) unusable.

    The day build (``build.py``) turns it into an error issue; the file index (``discover.py``) keeps
    its message as the reason a file has no time span.
    """

    def __init__(self, file: str, message: str, line: int | None = None) -> None:
        super().__init__(f"{file}: {message}")
        self.file = file
        self.message = message
        self.line = line

    def issue(self) -> IngestIssue:
        """The error as an issue record."""
        return IngestIssue(self.file, self.line, "error", self.message)


@dataclass
class DayLog:
    """What building one vehicle-day gathered besides its rows.

    ``files``: the files read, as named in the report and the table's metadata; ``frames_read``:
    frames (bus logs) or rows (decoded logs) read; ``dropped``: frames dropped by reason;
    ``extra``: further report fields of the source (e.g. NMEA line counts, Leaf Spy's cadence).
    """

    files: list[str] = field(default_factory=list)
    frames_read: int = 0
    dropped: Counter = field(default_factory=Counter)
    issues: list[IngestIssue] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    def absorb(self, other: DayLog) -> None:
        """Add everything ``other`` gathered (a trial that is kept)."""
        self.files.extend(other.files)
        self.frames_read += other.frames_read
        self.dropped.update(other.dropped)
        self.issues.extend(other.issues)
        self.extra.update(other.extra)
