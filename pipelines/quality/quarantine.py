"""The quarantine: vehicle-days whose telemetry failed its expectations, with the reason.

It is data, not a check status: a blocking Dagster check stops a whole downstream step, but one
bad day must not hold back the other days of a backfill, so every downstream query filters on
this table instead (``lake/quarantine/telemetry_1hz.parquet``).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, date, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipelines.layout import LakeLayout
from pipelines.objectstore import ObjectPath
from pipelines.storage import atomic_path

SCHEMA = pa.schema(
    [
        pa.field("vehicle_id", pa.string(), nullable=False),
        pa.field("date", pa.date32(), nullable=False),
        pa.field("reason", pa.string(), nullable=False),
        pa.field("report", pa.string()),
        pa.field("run_id", pa.string()),
        pa.field("recorded_at", pa.timestamp("us", tz="UTC"), nullable=False),
    ]
)


@dataclass(frozen=True)
class QuarantineEntry:
    vehicle_id: str
    date: date
    reason: str
    report: str = ""
    run_id: str | None = None


def quarantine_path(lake_root: Path | ObjectPath, asset: str = "telemetry_1hz") -> Path | ObjectPath:
    """The quarantine table of ``asset`` in the lake (it may not exist yet)."""
    return LakeLayout(lake_root).quarantine(asset)


def load(lake_root: Path | ObjectPath, asset: str = "telemetry_1hz") -> pa.Table:
    """The quarantine table of ``asset`` (empty when there is none), from a local or object-store lake."""
    path = quarantine_path(lake_root, asset)
    if not path.exists():
        return SCHEMA.empty_table()
    with path.open("rb") as handle:
        return pq.read_table(handle)


def update(
    lake_root: Path | ObjectPath,
    validated: Iterable[tuple[str, date]],
    entries: Iterable[QuarantineEntry],
    asset: str = "telemetry_1hz",
) -> pa.Table:
    """Replace the verdicts of the ``validated`` vehicle-days: passed ones leave, failed ones enter.

    Vehicle-days not validated in this pass keep their previous verdict, so a rerun of one day
    never forgets another day's quarantine.
    """
    touched = {(v, d) for v, d in validated}
    entries = _merged(entries)
    touched |= {(e.vehicle_id, e.date) for e in entries}
    old = load(lake_root, asset).to_pylist()
    kept = [row for row in old if (row["vehicle_id"], row["date"]) not in touched]
    now = datetime.now(UTC)
    new = [
        {
            "vehicle_id": e.vehicle_id,
            "date": e.date,
            "reason": e.reason,
            "report": e.report,
            "run_id": e.run_id,
            "recorded_at": now,
        }
        for e in entries
    ]
    rows = sorted(kept + new, key=lambda r: (r["vehicle_id"], r["date"]))
    table = pa.Table.from_pylist(rows, schema=SCHEMA)
    with atomic_path(quarantine_path(lake_root, asset)) as tmp:
        pq.write_table(table, tmp)
    return table


def _merged(entries: Iterable[QuarantineEntry]) -> list[QuarantineEntry]:
    """One entry per vehicle-day: a day can fail for several reasons at once."""
    by_key: dict[tuple[str, date], QuarantineEntry] = {}
    for e in entries:
        key = (e.vehicle_id, e.date)
        if key in by_key:
            old = by_key[key]
            e = QuarantineEntry(
                e.vehicle_id, e.date, f"{old.reason}; {e.reason}", f"{old.report}\n{e.report}", e.run_id
            )
        by_key[key] = e
    return list(by_key.values())
