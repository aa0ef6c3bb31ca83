"""Build one vehicle-day of ``telemetry_1hz`` from every file whose time span overlaps the day.

The one place a day is assembled, for every source: which files belong to the day, which source
they are (one per day), and the report. CAN bus logs are assembled in ``build_can.py``; the
decoded-sample sources (Leaf Spy, TUM) here, each with its own day rule.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipelines.ingest.build_can import build_can_day
from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.derive import derive
from pipelines.ingest.discover import FileEntry, build_index, day_bounds_us
from pipelines.ingest.errors import DayLog, IngestError, IngestIssue
from pipelines.ingest.formats import registry
from pipelines.ingest.frames import BULK_GAP_US
from pipelines.ingest.lake import empty_table, to_table
from pipelines.ingest.quality import day_profile, flag_shares
from pipelines.ingest.resample import ANY, MEAN, last, resample

DROP_REASONS = (
    "bad_crc",
    "stuck_counter",
    "corrupt_line",
    "duplicate",
    "out_of_order",
    "sentinel",
    "bad_dlc",
    "overlap",
    "outside_span",
)


@dataclass
class IngestResult:
    """One vehicle-day: the telemetry table, the partition's report and the issues found."""

    table: pa.Table
    report: dict
    issues: list[IngestIssue] = field(default_factory=list)


def _overlaps(e: FileEntry, lo: int, hi: int) -> bool:
    return e.start_us is not None and e.end_us is not None and e.start_us < hi and e.end_us >= lo


_NAME_DATE = re.compile(r"(\d{4})-?(\d{2})-?(\d{2})")


def _refused(e: FileEntry, day: date) -> IngestIssue | None:
    """An unreadable file is an error of the day its name dates (or of every day, when its name has no
    date), and no concern of the other days.

    Its content gives no time span, so the name is the only clue to the day it was meant for: one empty
    upload dated 2014-02-01 is that day's problem, not the problem of every day of the vehicle.
    """
    named = {m.groups() for m in _NAME_DATE.finditer(e.name)}
    elsewhere = bool(named) and (f"{day:%Y}", f"{day:%m}", f"{day:%d}") not in named
    return None if elsewhere else IngestIssue(e.name, None, "error", f"refused: {e.note}")


def build_telemetry_day(
    vehicle_dir: Path,
    config: VehicleConfig,
    day: date,
    index_path: Path | None = None,
    entries: list[FileEntry] | None = None,
    *,
    engine: str = "stream",
) -> IngestResult:
    """The ``telemetry_1hz`` rows of local day ``day``; never raises on bad input.

    ``entries``: the folder's file index, when the caller builds many days at once (a backfill
    indexes the folder once, not once per day). ``engine``: how CAN bus logs are read, ``stream``
    (vectorised parse, bounded memory; the default) or ``simple`` (regex per line, the whole day in
    memory: the reference the stream is tested against). Both give the same table and report.
    """
    if engine not in ("stream", "simple"):
        raise ValueError(f"engine must be 'stream' or 'simple', not {engine!r}")
    vehicle_dir = Path(vehicle_dir)
    log = DayLog()
    lo, hi = day_bounds_us(day, config.tz)
    source: str | None = None
    try:
        if entries is None:
            entries = build_index(vehicle_dir, config, index_path)
        for e in entries:
            # Unrecognised, or recognised but unreadable (no span, and a reason): refused, not skipped.
            unusable = e.format is None or (e.start_us is None and e.note is not None)
            if unusable and (issue := _refused(e, day)) is not None:
                log.issues.append(issue)
        usable = [
            e
            for e in entries
            if e.format is not None
            and (config.format is None or e.format == config.format or e.format in registry.SIDE_FORMATS)
        ]
        usable_names = {e.name for e in usable}
        for e in entries:
            if e.format is not None and e.name not in usable_names:
                log.issues.append(
                    IngestIssue(
                        e.name,
                        None,
                        "warning",
                        f"ignored: {e.format} file but vehicle.toml says format = {config.format}",
                    )
                )
        day_files = [e for e in usable if _overlaps(e, lo, hi)]
        kinds = sorted({e.format for e in day_files if e.format not in registry.SIDE_FORMATS})
        if len(kinds) > 1:
            raise IngestError(
                "(vehicle folder)",
                f"ambiguous: files of formats {kinds} cover {day}; expected one source per vehicle "
                "(keep one, or set format in vehicle.toml)",
            )
        if not kinds:
            df = None
        else:
            source = kinds[0]
            data = [e for e in day_files if e.format == source]
            if source in registry.CAN_FORMATS:
                gps = [e for e in day_files if e.format == "nmea"]
                df = build_can_day(vehicle_dir, config, data, gps, log, source, engine)
            else:
                df = _SAMPLE_DAYS[source](vehicle_dir, config, data, log)
    except IngestError as exc:
        log.issues.append(exc.issue())
        df = None
    if df is None or df.height == 0:
        table = empty_table()
    else:
        df = df.filter((pl.col("ts_us") >= lo) & (pl.col("ts_us") < hi))
        df = df.with_columns(pl.lit(config.vehicle_id).alias("vehicle_id"), pl.lit(source).alias("source"))
        table = to_table(df, log.files)
    return IngestResult(table, _report(config, day, source, log, table), log.issues)


def _report(config: VehicleConfig, day: date, source: str | None, log: DayLog, table: pa.Table) -> dict:
    n = table.num_rows
    lapses = int(pa.compute.sum(table["is_lapse"]).as_py() or 0) if n else 0
    longest = float(pa.compute.max(table["lapse_s"]).as_py() or 0.0) if n else 0.0
    no_fix = int(n - (pa.compute.sum(table["gps_fix"]).as_py() or 0)) if n else 0
    return {
        "vehicle_id": config.vehicle_id,
        "date": day.isoformat(),
        "source": source,
        "files_read": log.files,
        "frames_read": log.frames_read,
        "frames_dropped": {r: int(log.dropped.get(r, 0)) for r in DROP_REASONS},
        "seconds_written": n,
        "lapses": lapses,
        "longest_lapse_s": longest,
        "seconds_without_gps_fix": no_fix,
        "quality": flag_shares(table),
        "issues": {
            "errors": sum(i.severity == "error" for i in log.issues),
            "warnings": sum(i.severity == "warning" for i in log.issues),
        },
        **log.extra,
    }


# ----------------------------------------------------------------------------- decoded samples
def _read_samples(
    vehicle_dir: Path, config: VehicleConfig, e: FileEntry
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    fmt = registry.get(e.format)  # type: ignore[arg-type]
    assert fmt.read is not None  # every data format can be read
    return fmt.read(vehicle_dir / e.name, e.name, vehicle_dir, config.tz)


def _tum_day(
    vehicle_dir: Path, config: VehicleConfig, files: list[FileEntry], log: DayLog
) -> pl.DataFrame | None:
    """TUM trips to 1 Hz (the sheet gives the clock); one file is one trip, ``source_trip`` its row."""
    parts = []
    for e in files:
        s, counts, issues = _read_samples(vehicle_dir, config, e)
        log.issues.extend(issues)
        if issues:  # a trip that cannot be read or dated: said in the issue, nothing kept
            continue
        log.files.append(e.name)
        log.frames_read += counts["frames_read"]
        parts.append(s)
    if not parts:
        return None
    raw = pl.concat(parts).sort("ts_us")
    dup = raw.is_duplicated() if raw.height else None
    if dup is not None and dup.any():
        log.dropped["duplicate"] += int(dup.sum())
        raw = raw.unique(maintain_order=True)
    raw = raw.with_columns(pl.col("elevation_m").alias("alt_m"), pl.col("speed_kmh").alias("speed_can_kmh"))
    aggs = {
        "battery_voltage_v": MEAN,
        "battery_current_a": MEAN,
        "battery_power_kw": MEAN,
        "speed_can_kmh": MEAN,
        "alt_m": MEAN,
        "heater_power_w": MEAN,
        "hvac_on": ANY,
        "source_trip": last(1),
    }
    df = resample(
        raw,
        aggs,
        [(raw.select("ts_us", "soc_pct", "ambient_c"), {"soc_pct": last(10), "ambient_c": last(60)})],
    )
    df = df.with_columns(
        pl.lit(None, dtype=pl.Float64).alias(c)
        for c in ("lat", "lon", "gids", "charge_limit_kw", "discharge_limit_kw")
    )
    df = df.with_columns(pl.lit(False).alias("gps_fix"))
    return derive(df, cadence_s=1.0, has_can_speed=True, profile=day_profile(config, "tum_i3", log.extra))


def _leafspy_day(
    vehicle_dir: Path, config: VehicleConfig, files: list[FileEntry], log: DayLog
) -> pl.DataFrame | None:
    """Leaf Spy rows of the day's files at their own cadence (no invented rows), derived columns added."""
    parts = []
    report_name = registry.get("leafspy").report_name
    for e in files:
        df, counts, issues = _read_samples(vehicle_dir, config, e)
        log.issues.extend(issues)
        log.frames_read += counts.get("frames_read", 0)
        log.dropped["corrupt_line"] += counts.get("corrupt_line", 0)
        if df.height and e.start_us is not None and e.end_us is not None:
            # a phone clock gone wild on a few rows: outside the file's bulk span, dropped and named
            far = (pl.col("ts_us") < e.start_us - BULK_GAP_US) | (pl.col("ts_us") > e.end_us + BULK_GAP_US)
            lines = df.filter(far)["line"].to_list()
            if lines:
                shown = ", ".join(str(x) for x in lines[:5])
                log.issues.append(
                    IngestIssue(
                        report_name(e.name),
                        lines[0],
                        "warning",
                        f"{len(lines)} row(s) far outside the file's own time span (a clock jump) were "
                        f"dropped, at line(s) {shown}",
                    )
                )
                log.dropped["outside_span"] += len(lines)
                df = df.filter(~far)
        if df.height:
            log.files.append(report_name(e.name))
            parts.append(df)
    if not parts:
        return None
    raw = pl.concat(parts).sort("ts_us")
    n = raw.height
    raw = raw.unique("ts_us", keep="first", maintain_order=True)
    log.dropped["duplicate"] += n - raw.height
    aggs = {c: MEAN for c in ("battery_voltage_v", "battery_current_a", "battery_power_kw", "speed_can_kmh", "gids",
                              "soc_pct", "ambient_c", "heater_power_w", "lat", "lon", "alt_m")}  # fmt: skip
    aggs.update({"hvac_on": ANY, "plugged": ANY, "gps_fix": ANY})
    df = resample(raw, aggs, [])
    cadence = float(np.median(np.diff(df["ts_us"].to_numpy()))) / 1e6 if df.height > 2 else 5.0
    df = df.with_columns(
        pl.lit(None, dtype=pl.Int32).alias("source_trip"),
        pl.lit(None, dtype=pl.Float64).alias("charge_limit_kw"),
        pl.lit(None, dtype=pl.Float64).alias("discharge_limit_kw"),
    )
    log.extra["nominal_cadence_s"] = cadence
    pack = raw["pack_ah"].drop_nulls() if "pack_ah" in raw.columns else pl.Series([], dtype=pl.Float64)
    pack_ah = float(pack.median()) if pack.len() else None  # type: ignore[arg-type]
    profile = day_profile(config, "leafspy", log.extra, pack_ah)
    return derive(df, cadence_s=max(cadence, 1.0), has_can_speed=True, profile=profile)


# The day rule of each decoded-sample format: its rows are resampled (TUM, 10 Hz) or kept at their
# own cadence (Leaf Spy, ~5 s) -- a telemetry decision, not a fact of the file format.
_SAMPLE_DAYS = {"tum_i3": _tum_day, "leafspy": _leafspy_day}
