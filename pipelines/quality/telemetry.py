"""Validate many ``telemetry_1hz`` partitions in one GX pass and decide which go into quarantine."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import date
from typing import Any

import pandas as pd
import pyarrow as pa

from pipelines.quality.gx import ValidationOutcome, validate_frame
from pipelines.quality.quarantine import QuarantineEntry
from pipelines.vehicles.profiles import PROFILES, UNKNOWN, VehicleProfile

SUITE = "telemetry_1hz"
PARTITION = "partition"


@dataclass(frozen=True)
class TelemetryVerdict:
    outcome: ValidationOutcome
    quarantined: list[QuarantineEntry]
    passed: list[tuple[str, date]]


def crc_pass_rate(report: Mapping[str, Any]) -> float:
    """Share of the day's frames that passed their CRC, from an ingest report (1.0 with no frames)."""
    dropped = report.get("frames_dropped", {}) or {}
    frames = int(report.get("crc_checked") or report.get("frames_read") or 0)
    return 1.0 if frames <= 0 else max(0.0, 1.0 - int(dropped.get("bad_crc", 0)) / frames)


def validation_frame(
    tables: Mapping[tuple[str, date], pa.Table], reports: Mapping[tuple[str, date], Mapping]
) -> pd.DataFrame:
    """Concatenate partitions with the derived columns the suite checks."""
    frames = []
    for (vehicle_id, day), table in tables.items():
        df = table.to_pandas()
        df[PARTITION] = f"{vehicle_id}|{day.isoformat()}"
        ts = pd.to_datetime(df["ts"], utc=True)
        df["ts_step_s"] = ts.diff().dt.total_seconds().fillna(1.0)
        simple = df["battery_voltage_v"] * df["battery_current_a"] / 1000.0
        df["power_vi_gap_kw"] = (df["battery_power_kw"] - simple).abs()
        report = reports.get((vehicle_id, day), {})
        df["crc_pass_rate"] = crc_pass_rate(report)
        flags = df["quality_flags"] if "quality_flags" in df else pd.Series(0, index=df.index)
        df["quality_ok"] = flags.fillna(0).astype("int64") == 0
        df["within_profile"] = within_profile(df, PROFILES.get(str(report.get("profile")), UNKNOWN))
        frames.append(df)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def within_profile(df: pd.DataFrame, profile: VehicleProfile) -> pd.Series:
    """Whether each row's battery and speed values are inside the day's profile bounds (or null)."""
    ok = pd.Series(True, index=df.index)
    for column, (lo, hi) in (
        ("battery_voltage_v", profile.voltage_bounds),
        ("battery_current_a", profile.current_bounds_a),
        ("battery_power_kw", profile.power_bounds_kw),
        ("speed_can_kmh", profile.speed_bounds_kmh),
    ):
        if column in df:
            x = df[column]
            ok &= x.isna() | x.between(lo, hi)
    return ok


def judge_partitions(
    tables: Mapping[tuple[str, date], pa.Table],
    reports: Mapping[tuple[str, date], Mapping],
    run_id: str | None = None,
) -> TelemetryVerdict:
    """Validate every non-empty partition in one pass; failing ones become quarantine entries.

    A partition whose raw frames all fell away (read, but not one usable second left) is quarantined
    too: GX sees no rows there, yet the day's data is bad, not absent.
    """
    non_empty = {k: t for k, t in tables.items() if t.num_rows > 0}
    emptied = [
        QuarantineEntry(v, d, "no usable seconds", _emptied_report(reports.get((v, d), {})), run_id)
        for (v, d), t in tables.items()
        if t.num_rows == 0 and int(reports.get((v, d), {}).get("frames_read") or 0) > 0
    ]
    if not non_empty:
        return TelemetryVerdict(ValidationOutcome(SUITE, 0, [], {}, []), emptied, [])
    outcome = validate_frame(validation_frame(non_empty, reports), SUITE, partition_column=PARTITION)
    quarantined, passed = list(emptied), []
    for vehicle_id, day in non_empty:
        key = f"{vehicle_id}|{day.isoformat()}"
        if key in outcome.partition_failures:
            failures = outcome.partition_failures[key]
            reason = "; ".join(sorted({f"{f.expectation}({f.column})" for f in failures}))
            quarantined.append(QuarantineEntry(vehicle_id, day, reason, outcome.report(key), run_id))
        else:
            passed.append((vehicle_id, day))
    return TelemetryVerdict(outcome, quarantined, passed)


def _emptied_report(report: Mapping[str, Any]) -> str:
    dropped = {k: v for k, v in (report.get("frames_dropped") or {}).items() if v}
    return f"{report.get('frames_read', 0)} frames read, none left a usable second; dropped: {dropped}"
