"""The quarantine: vehicle-days whose telemetry failed its expectations, with the reason.

It is data, not a check status: a blocking Dagster check stops a whole downstream step, but one
bad day must not hold back the other days of a backfill, so every downstream query filters on
this table instead. It is kept as one object per vehicle shard
(``lake/quarantine/telemetry_1hz/shard=<S>.parquet``), so it has the shard-day objects' writers and
locks: two runs of different shards never race on one lake-wide object.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from datetime import UTC, date, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from pipelines.layout import LakeLayout
from pipelines.objectstore import ObjectPath
from pipelines.shards import shard_key, shard_of
from pipelines.storage import atomic_path, no_lock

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


def quarantine_objects(lake_root: Path | ObjectPath, asset: str = "telemetry_1hz") -> list[Path | ObjectPath]:
    """The shard quarantine objects of ``asset`` that exist (none yet: an empty list)."""
    return LakeLayout(lake_root).quarantine_objects(asset)


def _read(path: Path | ObjectPath) -> pa.Table:
    if not path.exists():
        return SCHEMA.empty_table()
    with path.open("rb") as handle:
        return pq.read_table(handle, schema=SCHEMA)


def load(lake_root: Path | ObjectPath, asset: str = "telemetry_1hz") -> pa.Table:
    """The quarantine table of ``asset``: every shard's rows (empty when there is none), local or object store."""
    tables = [_read(path) for path in quarantine_objects(lake_root, asset)]
    return pa.concat_tables(tables) if tables else SCHEMA.empty_table()


def update(
    lake_root: Path | ObjectPath,
    validated: Iterable[tuple[str, date]],
    entries: Iterable[QuarantineEntry],
    asset: str = "telemetry_1hz",
    lock: Callable[[str], AbstractContextManager[None]] = no_lock,
) -> None:
    """Replace the verdicts of the ``validated`` vehicle-days: passed ones leave, failed ones enter.

    Vehicle-days not validated in this pass keep their previous verdict, so a rerun of one day
    never forgets another day's quarantine. Each shard's object is read, replaced and written
    atomically under ``lock(shard)``, the lock its shard-day objects are written under: two runs of
    different shards never write the same object, and a cluster that runs one shard at a time
    (the ``ev-energy/shard`` tag limit) keeps every object to one writer across hosts.
    """
    entries = _merged(entries)
    touched_by_shard: dict[str, set[tuple[str, date]]] = {}
    for vehicle_id, day in [*validated, *((e.vehicle_id, e.date) for e in entries)]:
        touched_by_shard.setdefault(_shard(vehicle_id), set()).add((vehicle_id, day))
    now = datetime.now(UTC)
    layout = LakeLayout(lake_root)
    for shard, touched in sorted(touched_by_shard.items()):
        new = [_row(e, now) for e in entries if _shard(e.vehicle_id) == shard]
        path = layout.quarantine(shard, asset)
        with lock(shard):
            old = _read(path).to_pylist()
            kept = [row for row in old if (row["vehicle_id"], row["date"]) not in touched]
            _write(path, kept + new)


def split_legacy(
    lake_root: Path | ObjectPath, lock: Callable[[str], AbstractContextManager[None]] = no_lock
) -> int:
    """Move the old lake-wide quarantine object into its shards' objects, then remove it; rows moved.

    Idempotent: a shard's rows are replaced by the old object's, so a crash before the removal and a
    rerun give the same objects. A vehicle-day that a newer shard object already holds keeps the
    newer verdict.
    """
    layout = LakeLayout(lake_root)
    path = layout.legacy_quarantine()
    if not path.exists():
        return 0
    old = _read(path).to_pylist()
    by_shard: dict[str, list[dict]] = {}
    for row in old:
        by_shard.setdefault(_shard(row["vehicle_id"]), []).append(row)
    for shard, rows in sorted(by_shard.items()):
        target = layout.quarantine(shard)
        with lock(shard):
            newer = _read(target).to_pylist()
            held = {(r["vehicle_id"], r["date"]) for r in newer}
            _write(target, newer + [r for r in rows if (r["vehicle_id"], r["date"]) not in held])
    path.unlink()
    return len(old)


def _write(path: Path | ObjectPath, rows: list[dict]) -> None:
    """One shard's quarantine object, atomically, its rows sorted by vehicle and day; a shard with
    nothing quarantined keeps no object. The caller holds the shard's lock."""
    if not rows:
        path.unlink(missing_ok=True)
        return
    rows = sorted(rows, key=lambda r: (r["vehicle_id"], r["date"]))
    with atomic_path(path) as tmp:
        pq.write_table(pa.Table.from_pylist(rows, schema=SCHEMA), tmp)


def _shard(vehicle_id: str) -> str:
    return shard_key(shard_of(vehicle_id))


def _row(e: QuarantineEntry, now: datetime) -> dict:
    return {
        "vehicle_id": e.vehicle_id,
        "date": e.date,
        "reason": e.reason,
        "report": e.report,
        "run_id": e.run_id,
        "recorded_at": now,
    }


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
