"""Issues found while ingesting: bad input is reported, never raised out of a run."""

from __future__ import annotations

from dataclasses import dataclass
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

    The orchestration in ``build.py`` catches it and turns it into an error issue.
    """

    def __init__(self, file: str, message: str, line: int | None = None) -> None:
        super().__init__(f"{file}: {message}")
        self.file = file
        self.message = message
        self.line = line

    def issue(self) -> IngestIssue:
        """The error as an issue record."""
        return IngestIssue(self.file, self.line, "error", self.message)
