"""The landing zone as the orchestration sees it: what changed since the last look, what to rebuild,
and which vehicles stopped uploading. Pure functions; the sensors and checks in ``assets`` call them.

The landing sensor's cursor remembers every upload it has seen (size and modification time), so a
file is processed once; a changed file (a re-upload) is processed again. Run keys derive from the
files' fingerprints, so a tick evaluated twice never launches a run twice. ``ev-energy run`` does not
go through the sensor: after a vehicle's run succeeds it records the fingerprints of the files that
run read (``HOME/.state/ingested/<vehicle_id>.json``), taken before the run started, and the sensor
counts a file as seen when its fingerprint matches either record; a re-upload matches neither.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta
from pathlib import Path

from pipelines import settings
from pipelines.ingest import (
    FileEntry,
    IngestError,
    build_index,
    discover_days,
    local_days,
    read_vehicle_config,
)
from pipelines.ingest.formats import registry
from pipelines.layout import VEHICLE_ID_RE, HomeLayout, LandingLayout, upload_files
from pipelines.storage import atomic_write_text

Fingerprints = dict[str, dict[str, str]]  # vehicle -> file (relative) -> "size:mtime_ns"


@dataclass(frozen=True)
class LandingPlan:
    """What one sensor tick should do."""

    new_vehicles: list[str]
    changed: dict[str, dict[str, str]]  # vehicle -> changed files with their fingerprints
    days: dict[str, list[date]]  # vehicle -> local days those files touch
    cursor: Fingerprints

    def files_digest(self, vehicle_id: str) -> str:
        """A short, stable digest of one vehicle's changed files: the run key of their run."""
        text = json.dumps(self.changed[vehicle_id], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def fingerprint_landing(root: Path, vehicles: list[str]) -> Fingerprints:
    """Size and mtime of every upload under each vehicle folder."""
    out: Fingerprints = {}
    for vehicle_id in vehicles:
        folder = Path(root) / vehicle_id
        files = {}
        for path in upload_files(folder):
            stat = path.stat()
            files[path.relative_to(folder).as_posix()] = f"{stat.st_size}:{stat.st_mtime_ns}"
        out[vehicle_id] = files
    return out


def plan_landing(
    current: Fingerprints,
    previous: Fingerprints,
    registered: set[str],
    days_of: Callable[[str, list[str]], list[date]],
    ingested: Fingerprints | None = None,
) -> LandingPlan:
    """Compare the landing zone with the cursor: new vehicles, new or changed files, the days they touch.

    ``ingested``: what ``ev-energy run`` recorded (:func:`load_ingested`); a file whose fingerprint
    matches the cursor or that record is done.
    """
    changed = {}
    days = {}
    ingested = ingested or {}
    for vehicle_id, files in current.items():
        seen = previous.get(vehicle_id, {})
        done = ingested.get(vehicle_id, {})
        fresh = {name: fp for name, fp in files.items() if fp not in (seen.get(name), done.get(name))}
        if fresh:
            touched = sorted(set(days_of(vehicle_id, sorted(fresh))))
            if touched:
                changed[vehicle_id] = fresh
                days[vehicle_id] = touched
    new_vehicles = sorted(v for v in current if v not in registered)
    return LandingPlan(new_vehicles, changed, days, current)


def load_cursor(raw: str | None) -> Fingerprints:
    """The sensor's cursor back from its JSON; a missing or unreadable cursor means nothing seen yet."""
    if not raw:
        return {}
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        return {}
    return value if isinstance(value, Mapping) else {}


def ingested_files(
    landing_root: Path, home: Path, vehicle_id: str, before: dict[str, str], first: date, last: date
) -> dict[str, str]:
    """The files of ``before`` (fingerprints taken before a run) whose data lies within ``first``..``last``.

    Those are the files a successful run over that range has fully read; a file with no time span
    (empty, unreadable) holds nothing to rebuild and counts as read too.
    """
    spans = file_days(landing_root, home, vehicle_id)
    return {name: fp for name, fp in before.items() if all(first <= d <= last for d in spans.get(name, ()))}


def record_ingested(home: Path, vehicle_id: str, files: dict[str, str]) -> None:
    """Add ``files`` (name -> fingerprint) to what ``ev-energy run`` ingested for one vehicle."""
    path = HomeLayout(home).ingested(vehicle_id)
    record = {**load_ingested(home, [vehicle_id]).get(vehicle_id, {}), **files}
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(record, indent=1, sort_keys=True))


def load_ingested(home: Path, vehicles: list[str]) -> Fingerprints:
    """What ``ev-energy run`` ingested, per vehicle (vehicles it never ran are absent)."""
    layout = HomeLayout(home)
    out: Fingerprints = {}
    for vehicle_id in vehicles:
        try:
            value = json.loads(layout.ingested(vehicle_id).read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(value, Mapping):
            out[vehicle_id] = {str(k): str(v) for k, v in value.items()}
    return out


def rebuild_window(first_new: date, last_new: date) -> tuple[date, date]:
    """The days to rebuild when ``first_new``..``last_new`` changed: the day before as well.

    The trips of day D read the telemetry of D+1, so the last trip of the day before may continue into
    the first new day; every write replaces, so the extra day is harmless. Never before the partitions.
    """
    return max(first_new - timedelta(days=1), settings.partitions_start_date()), last_new


def days_touched(landing_root: Path, home: Path) -> Callable[[str, list[str]], list[date]]:
    """The local days each vehicle's named files hold data for, through the ingest file index."""

    def days_of(vehicle_id: str, files: list[str]) -> list[date]:
        spans = file_days(landing_root, home, vehicle_id)
        # Side files (GPS) count too: a late NMEA upload changes the day's telemetry.
        return sorted({d for name in files for d in spans.get(name, ())})

    return days_of


def file_days(landing_root: Path, home: Path, vehicle_id: str) -> dict[str, list[date]]:
    """The local days each upload of a vehicle holds data for, through the ingest file index
    (files without a time span, empty or unreadable, are absent)."""
    vehicle_dir = LandingLayout(Path(landing_root)).vehicle_dir(vehicle_id)
    config = read_vehicle_config(vehicle_dir)
    return {
        entry.name: local_days(entry.start_us, entry.end_us, config.tz)
        for entry in build_index(vehicle_dir, config, HomeLayout(home).file_index(vehicle_id))
        if entry.start_us is not None and entry.end_us is not None
    }


@dataclass(frozen=True)
class RefusedDays:
    """A vehicle folder, one of its days or one of its files that cannot be processed, and why (``day``
    None: all of it; ``file`` set: only that file)."""

    vehicle_id: str
    day: date | None
    reason: str
    file: str | None = None

    def __str__(self) -> str:
        return f"{self.vehicle_id}{'' if self.day is None else ' ' + self.day.isoformat()}: {self.reason}"

    def summary_line(self) -> str:
        """``vehicle/file: why`` for one file, as the run summary groups refused files by why; else ``str``."""
        if self.file is None:
            return str(self)
        return f"{self.vehicle_id}/{self.file}: {self.reason.removeprefix(f'file {self.file} refused: ')}"


class LandingDays(dict[str, list[date]]):
    """vehicle -> local days with data (a plain dict), and ``refused``: what was left out and why."""

    def __init__(self, days: Mapping[str, list[date]], refused: list[RefusedDays]) -> None:
        super().__init__(days)
        self.refused = refused


def _dated(fmt: str) -> bool:
    """Whether files of ``fmt`` carry their own time span (the TUM overview sheet does not)."""
    return registry.get(fmt).span is not None


def _refusal(entry: FileEntry) -> str:
    if entry.note:
        return entry.note
    # Recognised, but not one time-stamped record found (a cut header, a container with no frames):
    # without this the file was silently left out.
    return "not a known format" if entry.format is None else f"no time-stamped {entry.format} data in it"


def days_with_data(landing_root: Path, home: Path, vehicles: list[str] | None = None) -> LandingDays:
    """The local days with data, per vehicle folder of the landing zone (optionally only ``vehicles``).

    One bad input never stops the others: a folder whose name is no vehicle id, whose ``vehicle.toml``
    is invalid or whose files cannot be indexed, and every day before the first daily partition
    (``settings.partitions_start_date()``), is left out and named in ``refused`` with its reason; the
    other vehicles and days are returned as found.
    """
    landing = LandingLayout(Path(landing_root))
    layout = HomeLayout(home)
    found = landing.vehicle_ids()
    refused: list[RefusedDays] = []
    if vehicles:
        missing = sorted(set(vehicles) - set(found))
        if missing:
            raise FileNotFoundError(f"no vehicle folder {', '.join(missing)} under {landing.root}")
        found = [v for v in found if v in vehicles]
    elif landing.root.is_dir():
        refused += [
            RefusedDays(p.name, None, f"folder name is not a vehicle id ({VEHICLE_ID_RE.pattern}); not read")
            for p in sorted(landing.root.iterdir())
            if p.is_dir() and not p.name.startswith(".") and p.name not in found
        ]
    first_day = settings.partitions_start_date()
    days = {}
    for vehicle_id in found:
        vehicle_dir = landing.vehicle_dir(vehicle_id)
        try:
            config = read_vehicle_config(vehicle_dir)
            found_days = sorted(discover_days(vehicle_dir, config, layout.file_index(vehicle_id)))
            index = build_index(vehicle_dir, config, layout.file_index(vehicle_id))  # cached just now
        except IngestError as exc:
            refused.append(RefusedDays(vehicle_id, None, str(exc.issue())))
            continue
        except OSError as exc:
            refused.append(RefusedDays(vehicle_id, None, f"cannot index the folder ({exc})"))
            continue
        refused += [
            RefusedDays(vehicle_id, None, f"file {e.name} refused: {_refusal(e)}", file=e.name)
            for e in index
            if e.format is None or (e.start_us is None and (e.note is not None or _dated(e.format)))
        ]
        early = [d for d in found_days if d < first_day]
        refused += [
            RefusedDays(vehicle_id, d, f"before the first daily partition {first_day} (EV_ENERGY_START_DATE)")
            for d in early
        ]
        days[vehicle_id] = [d for d in found_days if d >= first_day]
    return LandingDays(days, refused)


@dataclass(frozen=True)
class VehicleFreshness:
    """How long ago a vehicle last uploaded, and whether that is too long."""

    vehicle_id: str
    newest_upload: datetime | None
    age: timedelta | None
    stale: bool


def vehicle_freshness(
    vehicle_dir: Path, now: datetime | None = None, threshold: timedelta | None = None
) -> VehicleFreshness:
    """The age of the newest upload of one vehicle folder against ``threshold`` (default: settings)."""
    now = now or datetime.now(UTC)
    threshold = threshold or settings.stale_after()
    mtimes = [p.stat().st_mtime for p in upload_files(vehicle_dir)]
    if not mtimes:
        return VehicleFreshness(Path(vehicle_dir).name, None, None, True)
    newest = datetime.fromtimestamp(max(mtimes), UTC)
    age = now - newest
    return VehicleFreshness(Path(vehicle_dir).name, newest, age, age > threshold)


def fleet_freshness(landing_root: Path, now: datetime | None = None) -> list[VehicleFreshness]:
    """The freshness of every vehicle folder of the landing zone, by vehicle id."""
    landing = LandingLayout(Path(landing_root))
    return [vehicle_freshness(landing.vehicle_dir(v), now) for v in landing.vehicle_ids()]


def freshness_table(rows: list[VehicleFreshness], latest: Mapping[str, Mapping] | None = None) -> str:
    """The freshness of every vehicle as a Markdown table (the check's metadata); ``latest``: per
    vehicle its newest ok day and last status from ``vehicle_days`` (absent: never ingested)."""
    latest = latest or {}
    lines = [
        "| vehicle | newest upload (UTC) | age (h) | stale | last day ok | last day's status |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        state = latest.get(r.vehicle_id, {})
        ingested = f"{state.get('last_ok_day') or '-'} | {state.get('last_status') or '-'}"
        if r.newest_upload is None or r.age is None:
            lines.append(f"| {r.vehicle_id} | never | - | yes | {ingested} |")
        else:
            hours = r.age.total_seconds() / 3600
            stale = "yes" if r.stale else "no"
            lines.append(
                f"| {r.vehicle_id} | {r.newest_upload:%Y-%m-%d %H:%M} | {hours:.1f} | {stale} | {ingested} |"
            )
    return "\n".join(lines)
