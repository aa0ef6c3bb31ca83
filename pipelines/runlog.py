"""What one ``ev-energy run`` did, in a few lines: vehicles, days ok, days quarantined and why, files
refused, warnings by kind with counts, and where the full log is.

Plain data and text: ``assets.runner`` gathers the facts from the Dagster events of its runs and from
the lake's quarantine table; the same summary is printed and attached to the run in the UI.
"""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import pandas as pd

from pipelines.models.terms import MODEL_TERMS, TERM_LABELS
from pipelines.quality import quarantine

# An ingest issue as the telemetry stage logs it: "<vehicle> <day>: <severity>: <file>[:<line>]: <message>".
ISSUE_RE = re.compile(
    r"^(?P<vehicle>\S+) (?P<day>\d{4}-\d{2}-\d{2}): (?P<severity>warning|error): "
    r"(?P<file>.+?)(?::(?P<line>\d+))?: (?P<message>.*)$",
    re.DOTALL,
)
NUMBER_RE = re.compile(r"\b(0x[0-9A-Fa-f]+|[0-9A-Fa-f]*\d[0-9A-Fa-f]*(\.\d+)?)\b")
NUMBERS_RE = re.compile(r"N(, N)+")  # "lines 3, 17, 80" and "lines 3" are one kind
MAX_LISTED = 6


def warning_kind(text: str) -> str:
    """A warning's kind: its message without the vehicle, day, file, line and numbers.

    ``leaf01 2013-01-05: warning: leaf01_2013-01-05.log.gz:812: CRC mismatch on 0x1DB (got 3A)``
    -> ``CRC mismatch on N (got N)``.
    """
    match = ISSUE_RE.match(text.strip())
    message = match["message"] if match else text.strip()
    message = message.splitlines()[0] if message else ""
    kind = NUMBERS_RE.sub("N", NUMBER_RE.sub("N", message)).strip()
    return kind[:90] or "(empty)"


def refused_file(text: str) -> str | None:
    """``vehicle/file: why`` for an ingest error (a file that could not be read), else None."""
    match = ISSUE_RE.match(text.strip())
    if not match or match["severity"] != "error":
        return None
    return f"{match['vehicle']}/{match['file']}: {match['message'].splitlines()[0][:120]}"


@dataclass(frozen=True)
class QuarantinedDay:
    vehicle_id: str
    day: str
    reason: str


@dataclass
class RunSummary:
    """The facts of one ``ev-energy run`` (many Dagster runs: one per vehicle, then the models)."""

    name: str
    log_path: Path
    vehicles: list[str] = field(default_factory=list)
    runs: list[str] = field(default_factory=list)
    vehicle_days: int = 0  # partitions the runs covered
    days_with_data: int = 0
    quarantined: list[QuarantinedDay] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    warnings: Counter = field(default_factory=Counter)  # kind -> count
    failures: list[str] = field(default_factory=list)  # "<step> (<run>): <error>"
    seconds: float = 0.0

    @property
    def success(self) -> bool:
        """The pipeline ran: no stage failed (quarantined days are data, not a failure)."""
        return not self.failures

    @property
    def days_ok(self) -> int:
        return max(self.days_with_data - len(self.quarantined), 0)

    def add_warning(self, text: str) -> None:
        self.warnings[warning_kind(text)] += 1

    def add_error(self, text: str) -> None:
        """An error record of a run: a refused file when it is an ingest issue, else a warning of its kind."""
        refused = refused_file(text)
        if refused is None:
            self.add_warning(text)
        elif refused not in self.refused:
            self.refused.append(refused)

    def add_quarantine(self, lake_root: Path) -> None:
        """The days the lake's quarantine table holds from these runs, with their reasons."""
        runs = set(self.runs)
        rows = quarantine.load(lake_root).to_pylist()
        self.quarantined = [
            QuarantinedDay(r["vehicle_id"], str(r["date"]), r["reason"])
            for r in rows
            if r["run_id"] in runs and r["vehicle_id"] in self.vehicles
        ]

    def lines(self) -> list[str]:
        """The summary as printed: a dozen lines however many days or warnings there were."""
        status = "succeeded" if self.success else "FAILED"
        out = [
            f"Run {self.name} {status} in {self.seconds:.0f} s ({len(self.runs)} Dagster runs)",
            f"  vehicles:         {len(self.vehicles)} ({', '.join(self.vehicles[:8])}"
            f"{', …' if len(self.vehicles) > 8 else ''})",
            f"  vehicle-days ok:  {self.days_ok} of {self.days_with_data} with data "
            f"({self.vehicle_days} partitions)",
            f"  quarantined:      {len(self.quarantined)} days",
        ]
        reasons = [f"    {q.vehicle_id} {q.day}: {_short(q.reason)}" for q in self.quarantined]
        out += _capped(reasons, "days")
        out.append(f"  inputs refused:   {len(self.refused)}")
        by_reason: dict[str, list[str]] = {}
        for refused in self.refused:
            name, _, why = refused.partition(": ")
            by_reason.setdefault(why, []).append(name)
        out += _capped(
            [
                f"    {len(names):6d}  {_short(why, 60)} ({names[0]}{', …' if len(names) > 1 else ''})"
                for why, names in sorted(by_reason.items(), key=lambda item: -len(item[1]))
            ],
            "reasons",
        )
        out.append(f"  warnings:         {sum(self.warnings.values())}")
        out += _capped([f"    {n:6d}  {kind}" for kind, n in self.warnings.most_common()], "kinds")
        for failure in self.failures:
            out.append(f"  failed:           {_short(failure, 200)}")
        out.append(f"  full log:         {self.log_path}")
        return out

    def markdown(self) -> str:
        """The same summary for the UI (Markdown tables)."""
        out = [
            f"**{'succeeded' if self.success else 'FAILED'}** in {self.seconds:.0f} s; "
            f"{len(self.vehicles)} vehicles; {self.days_ok} of {self.days_with_data} vehicle-days with "
            f"data ok; {len(self.quarantined)} quarantined; {len(self.refused)} inputs refused; "
            f"{sum(self.warnings.values())} warnings. Full log: `{self.log_path}`",
            "",
        ]
        if self.quarantined:
            out += ["| vehicle | day | reason |", "|---|---|---|"]
            out += [f"| {q.vehicle_id} | {q.day} | {_cell(q.reason)} |" for q in self.quarantined[:200]]
            out.append("")
        if self.refused:
            out += ["| input refused |", "|---|"] + [f"| {_cell(r)} |" for r in self.refused[:200]] + [""]
        if self.warnings:
            out += ["| warning | count |", "|---|---|"]
            out += [f"| {_cell(k)} | {n} |" for k, n in self.warnings.most_common()]
            out.append("")
        out += [f"- failed: {_cell(f)}" for f in self.failures]
        out.append(f"Dagster runs: {', '.join(self.runs)}")
        return "\n".join(out)


def _short(text: str, width: int = 110) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= width else text[: width - 1] + "…"


def _cell(text: str) -> str:
    return _short(text, 300).replace("|", "\\|")


def _capped(lines: list[str], what: str) -> list[str]:
    if len(lines) <= MAX_LISTED:
        return lines
    return [*lines[: MAX_LISTED - 1], f"    … and {len(lines) - MAX_LISTED + 1} more {what} (see the log)"]


def _b(value: object) -> str:
    if value is None or pd.isna(value):
        return "-"
    mantissa, exponent = f"{float(value):.2E}".split("E")
    return f"{mantissa}E{int(exponent)}"


def compact_tables(warehouse: Path) -> list[str]:
    """The fleet's coefficients B, one small table per year and over all years: models side by side.

    What a run prints last; the paper's full layout (SE, β, P, contributions) is in
    ``HOME/published/coefficients.md`` and the report.
    """
    if not warehouse.exists():
        return [f"no warehouse at {warehouse}"]
    with duckdb.connect(str(warehouse), read_only=True) as con:
        frame = con.execute(
            "SELECT model, year, term, b, n, adj_r2, status FROM coefficients WHERE vehicle_id IS NULL"
        ).df()
    if frame.empty:
        return ["no coefficients were published (too few trips?)"]
    models = [m for m in MODEL_TERMS if m in set(frame["model"])]
    terms = list(dict.fromkeys(t for m in models for t in MODEL_TERMS[m]))
    longest = list(max((MODEL_TERMS[m] for m in models), key=len))
    # The longest model's order; a term it lacks (hybrid's kinetic) just before its neighbours.
    terms.sort(
        key=lambda t: (
            longest.index(t)
            if t in longest
            else min(list(MODEL_TERMS[m]).index(t) for m in models if t in MODEL_TERMS[m]) - 0.5
        )
    )
    years = sorted({int(y) for y in frame["year"].dropna()})
    width = max(len("Coefficients B, all years"), *(len(TERM_LABELS[t]) + 2 for t in terms)) + 1
    out: list[str] = []
    marked: set[str] = set()
    for year in [*years, None]:
        at = frame[frame["year"].isna()] if year is None else frame[frame["year"] == year]
        by_model = {m: at[at["model"] == m].set_index("term") for m in models}
        heads = {m: (f.iloc[0] if not f.empty else None) for m, f in by_model.items()}
        title = f"Coefficients B, {'all years' if year is None else year}"
        out.append(f"{title:<{width}}" + "".join(f"{m.replace('_', ' '):>13}" for m in models))
        n_cells, r2_cells = [], []
        for h in heads.values():
            if h is None:
                n_cells.append("-")
                r2_cells.append("-")
                continue
            n_cells.append(str(int(h["n"])))
            star = "" if h["status"] == "ok" else "*"
            marked |= {h["status"]} - {"ok"}
            r2_cells.append(f"{h['adj_r2']:.3f}{star}" if pd.notna(h["adj_r2"]) else f"-{star}")
        out.append(f"{'  n':<{width}}" + "".join(f"{c:>13}" for c in n_cells))
        out.append(f"{'  adjusted R²':<{width}}" + "".join(f"{c:>13}" for c in r2_cells))
        for term in terms:
            cells = [_b(by_model[m].loc[term, "b"]) if term in by_model[m].index else "" for m in models]
            out.append(f"  {TERM_LABELS[term]:<{width - 2}}" + "".join(f"{c:>13}" for c in cells))
        out.append("")
    if marked:
        out.append(f"* fit marked {', '.join(sorted(marked))} (why: HOME/published/coefficients.md)")
    out.append("Fleet fits; SE, β, P and contributions: HOME/published/coefficients.md and report.html")
    return out
