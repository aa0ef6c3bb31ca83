"""Which vehicle-days a shard-day run processes, and what each of them became (``vehicle_days``).

A run covers shard-days (``pipelines.shards``) and names, in its config, which vehicles of those
shards to process (none named: every vehicle of the shards found in the landing zone). Its asset
bodies process only the (vehicle, day) pairs that need it: the days a vehicle's uploads hold data for,
and the days an earlier run already processed for it (so a deleted upload's day is rebuilt empty,
which clears what it left). Every write is a delete-then-insert per vehicle-day, so a filtered run
replaces exactly its vehicles' rows and leaves the other vehicles of the shard as they were.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path
from typing import Any

from pipelines.ingest.lake import read_reports
from pipelines.ingest.stage import TelemetryStageResult, ingest_vehicle_days
from pipelines.landing import days_with_data
from pipelines.layout import HomeLayout, LandingLayout
from pipelines.shards import shard_key, shard_of
from pipelines.warehouse.vehicle_days import (
    VehicleDayRow,
    Warehouse,
    read_run_vehicle_days,
    write_vehicle_days,
)

OK, QUARANTINED, EMPTY, REFUSED = "ok", "quarantined", "empty", "refused"
STATUSES = (OK, QUARANTINED, EMPTY, REFUSED)


@dataclass
class FleetSelection:
    """The vehicle-days one run processes, and the vehicles it could not read (with why)."""

    days: dict[str, list[date]] = field(default_factory=dict)  # vehicle -> days to process, sorted
    refused: dict[str, str] = field(default_factory=dict)  # vehicle -> why its folder cannot be read
    run_days: dict[str, list[date]] = field(
        default_factory=dict
    )  # vehicle -> every day of its shard in the run

    @property
    def pairs(self) -> int:
        return sum(len(d) for d in self.days.values())


def vehicles_of_shards(landing_root: Path, shards: Iterable[str]) -> list[str]:
    """The vehicle folders of the landing zone that fall into ``shards`` (keys ``s00``...), sorted."""
    wanted = set(shards)
    return [v for v in LandingLayout(Path(landing_root)).vehicle_ids() if shard_key(shard_of(v)) in wanted]


def select_vehicle_days(
    landing_root: Path, home: Path, days_by_shard: Mapping[str, list[date]], vehicles: Iterable[str] = ()
) -> FleetSelection:
    """The (vehicle, day) pairs of a run over ``days_by_shard`` (shard key -> days) to process.

    ``vehicles``: the run's filter (empty: every vehicle of the shards). A named vehicle outside the
    run's shards or without a landing folder is a mistake in the request, refused with a clear error
    rather than silently doing nothing.
    """
    named = sorted(set(vehicles))
    if named:
        outside = [v for v in named if shard_key(shard_of(v)) not in days_by_shard]
        if outside:
            where = ", ".join(f"{v} (shard {shard_key(shard_of(v))})" for v in outside)
            raise ValueError(
                f"vehicle filter names {where}, outside this run's shards {', '.join(days_by_shard)}: "
                "run it over its own shard (ev-energy run --vehicle V)"
            )
        found = set(LandingLayout(Path(landing_root)).vehicle_ids())
        missing = [v for v in named if v not in found]
        if missing:
            raise FileNotFoundError(f"no vehicle folder {', '.join(missing)} under {landing_root}")
        candidates = named
    else:
        candidates = vehicles_of_shards(landing_root, days_by_shard)
    selection = FleetSelection()
    if not candidates:
        return selection
    landing_days = days_with_data(landing_root, home, candidates)
    for r in landing_days.refused:
        if r.day is None and r.file is None:
            selection.refused[r.vehicle_id] = r.reason
    lake_root = HomeLayout(home).lake.root
    reported: dict[tuple[date, str], set[str]] = {}  # shard-day -> the vehicles its reports name

    def was_processed(vehicle_id: str, day: date) -> bool:
        key = (day, shard_key(shard_of(vehicle_id)))
        if key not in reported:
            reported[key] = set(read_reports(lake_root, *key))
        return vehicle_id in reported[key]

    for vehicle_id in candidates:
        run_days = days_by_shard[shard_key(shard_of(vehicle_id))]
        selection.run_days[vehicle_id] = run_days
        if vehicle_id in selection.refused:
            continue
        with_data = set(landing_days.get(vehicle_id, ())) & set(run_days)
        # A day an earlier run processed (its shard-day's reports name the vehicle) is rebuilt even
        # without data now: its upload was deleted or moved, and rebuilding it empty clears what it left.
        seen = {d for d in run_days if d not in with_data and was_processed(vehicle_id, d)}
        days = sorted(with_data | seen)
        if days:
            selection.days[vehicle_id] = days
    return selection


def days_of_run(
    landing_root: Path,
    home: Path,
    days_by_shard: Mapping[str, list[date]],
    vehicles: Iterable[str],
    run_id: str,
) -> dict[str, list[date]]:
    """The vehicle-days the warehouse stages of run ``run_id`` process: the ones its telemetry stage
    recorded in ``vehicle_days`` (every status but ``refused``), so the landing zone is scanned once
    per run, by the telemetry stage.

    A run without such rows (its telemetry step was not selected, or it re-executes a failed run's
    later steps under a new run id) selects them from the landing zone as the telemetry stage would.
    """
    rows = read_run_vehicle_days(Warehouse(home), run_id)
    if not rows:
        return select_vehicle_days(landing_root, home, days_by_shard, vehicles).days
    out: dict[str, list[date]] = {}
    for r in rows:
        if r.status != REFUSED:
            out.setdefault(r.vehicle_id, []).append(r.date)
    return {v: sorted(d) for v, d in sorted(out.items())}


def files_fingerprint(vehicle_dir: Path, files: Iterable[str]) -> str | None:
    """A short digest of the files a vehicle-day was built from (name, size, mtime); None when none."""
    parts = []
    for name in sorted(set(files)):
        try:
            stat = (Path(vehicle_dir) / name).stat()
            parts.append(f"{name}={stat.st_size}:{stat.st_mtime_ns}")
        except OSError:
            parts.append(f"{name}=missing")
    if not parts:
        return None
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def vehicle_day_rows(
    landing_root: Path,
    selection: FleetSelection,
    result: TelemetryStageResult,
    run_id: str,
    code_version: str,
) -> list[VehicleDayRow]:
    """One row per vehicle-day the run processed (and per run day of a vehicle it refused)."""
    rows = []
    for (vehicle_id, day), built in sorted(result.built.items()):
        key = f"{vehicle_id}|{day}"
        rows_written, files = built
        if key in result.quarantined:
            status, reason = QUARANTINED, result.quarantined[key]
        elif rows_written:
            status, reason = OK, None
        else:
            status, reason = EMPTY, "no data in the uploads for this day"
        rows.append(
            VehicleDayRow(
                vehicle_id=vehicle_id,
                date=day,
                shard=shard_key(shard_of(vehicle_id)),
                files_fingerprint=files_fingerprint(Path(landing_root) / vehicle_id, files),
                files=len(files),
                rows=rows_written,
                status=status,
                reason=reason,
                run_id=run_id,
                code_version=code_version,
            )
        )
    for vehicle_id, reason in sorted({**selection.refused, **result.refused}.items()):
        for day in selection.run_days.get(vehicle_id, ()):
            rows.append(
                VehicleDayRow(
                    vehicle_id=vehicle_id,
                    date=day,
                    shard=shard_key(shard_of(vehicle_id)),
                    files_fingerprint=None,
                    files=0,
                    rows=0,
                    status=REFUSED,
                    reason=reason,
                    run_id=run_id,
                    code_version=code_version,
                )
            )
    return rows


@dataclass
class ShardIngestResult:
    """The telemetry stage's result plus the ``vehicle_days`` rows this run wrote."""

    telemetry: TelemetryStageResult
    selection: FleetSelection
    vehicle_days: list[VehicleDayRow]

    def vehicles_with(self, status: str) -> dict[str, list[str]]:
        """vehicle -> its days of this run with ``status`` (what the checks name in their metadata)."""
        out: dict[str, list[str]] = {}
        for r in self.vehicle_days:
            if r.status == status:
                out.setdefault(r.vehicle_id, []).append(r.date.isoformat())
        return out


def ingest_shard_days(
    landing_root: Path,
    home: Path,
    days_by_shard: Mapping[str, list[date]],
    vehicles: Iterable[str],
    run_id: str,
    code_version: str,
    log: logging.Logger | Any,
) -> ShardIngestResult:
    """The telemetry stage of a shard-day run: select its vehicle-days, ingest them, record each one's
    outcome in the warehouse table ``vehicle_days`` (read back, so the checks report what was stored)."""
    selection = select_vehicle_days(landing_root, home, days_by_shard, vehicles)
    for vehicle_id, reason in selection.refused.items():
        log.error(f"{vehicle_id}: refused: {reason}")
    result = ingest_vehicle_days(Path(landing_root), home, selection.days, run_id=run_id, log=log)
    result.refused.update(selection.refused)
    rows = vehicle_day_rows(landing_root, selection, result, run_id, code_version)
    warehouse = Warehouse(home)
    write_vehicle_days(warehouse, rows)
    return ShardIngestResult(result, selection, read_run_vehicle_days(warehouse, run_id))


@dataclass(frozen=True)
class ShardRun:
    """One run to request: a shard's days ``first``..``last`` for ``vehicles`` (empty: all of the shard)."""

    shard: str
    first: date
    last: date
    vehicles: tuple[str, ...]
    digest: str  # of the files that caused it: stable, so a repeated tick requests it once


def shard_runs(
    windows: Mapping[str, tuple[date, date]], files: Mapping[str, Mapping[str, str]] | None = None
) -> list[ShardRun]:
    """Group vehicles' day windows (vehicle -> first, last) into runs: per shard, overlapping or
    adjacent windows merge into one run over their union with those vehicles.

    Merging keeps the runs few (one per shard for a day's uploads) at the price of building, for a
    vehicle whose window is shorter than the merged one, its other days with data too (idempotent).
    ``files``: vehicle -> changed file -> fingerprint, hashed into each run's digest.
    """
    files = files or {}
    by_shard: dict[str, list[tuple[date, date, str]]] = {}
    for vehicle_id, (first, last) in windows.items():
        by_shard.setdefault(shard_key(shard_of(vehicle_id)), []).append((first, last, vehicle_id))
    runs = []
    for shard, spans in sorted(by_shard.items()):
        spans.sort()
        groups: list[list[tuple[date, date, str]]] = []
        for span in spans:
            if groups and (span[0] - max(s[1] for s in groups[-1])).days <= 1:
                groups[-1].append(span)
            else:
                groups.append([span])
        for group in groups:
            vehicles = tuple(sorted(v for _, _, v in group))
            text = "\n".join(
                f"{v}/{name}={fp}" for v in vehicles for name, fp in sorted(files.get(v, {}).items())
            )
            first, last = min(s[0] for s in group), max(s[1] for s in group)
            digest = hashlib.sha256(f"{shard}:{first}:{last}\n{text}".encode()).hexdigest()[:16]
            runs.append(ShardRun(shard, first, last, vehicles, digest))
    return runs


def shards_with_vehicles(vehicles: Iterable[str]) -> dict[str, list[str]]:
    """shard key -> its vehicles, sorted, for the shards that have any."""
    out: dict[str, list[str]] = {}
    for vehicle_id in sorted(set(vehicles)):
        out.setdefault(shard_key(shard_of(vehicle_id)), []).append(vehicle_id)
    return dict(sorted(out.items()))
