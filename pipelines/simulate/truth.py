"""The simulator's truth as Parquet under ``TRUTH/`` (docs/contracts.md section 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipelines.simulate.faults import REJECT_SEVERITY

UTC_US = pl.Datetime("us", "UTC")

FAULT_SCHEMA = {
    "vehicle_id": pl.String,
    "start_ts": UTC_US,
    "end_ts": UTC_US,
    "kind": pl.String,
    "severity": pl.Float64,
    "trip_id": pl.String,
    "file": pl.String,
    "detail": pl.String,
}


def _ts(col: str) -> pl.Expr:
    return (pl.col(col) * 1_000_000).cast(pl.Int64).cast(UTC_US)


def assign_trips(fault_rows: list[dict], trips: list[dict]) -> None:
    """Fill ``trip_id`` of faults recorded without one (file faults) when they fall inside a trip."""
    if not trips:
        return
    by_vehicle: dict[str, tuple[np.ndarray, np.ndarray, list[str]]] = {}
    for vid in {t["vehicle_id"] for t in trips}:
        ts = sorted((t["start_ts"], t["end_ts"], t["trip_id"]) for t in trips if t["vehicle_id"] == vid)
        by_vehicle[vid] = (np.array([x[0] for x in ts]), np.array([x[1] for x in ts]), [x[2] for x in ts])
    for f in fault_rows:
        if f.get("trip_id") is not None or f["vehicle_id"] not in by_vehicle:
            continue
        starts, ends, ids = by_vehicle[f["vehicle_id"]]
        k = int(np.searchsorted(starts, f["start_s"], side="right")) - 1
        if k >= 0 and f["start_s"] <= ends[k] + 1:
            f["trip_id"] = ids[k]


def label_trips(trips: list[dict], fault_rows: list[dict]) -> None:
    """``should_reject`` at or above the severity threshold, ``benign_fault`` with any fault, else ``clean``."""
    touched = {f["trip_id"] for f in fault_rows if f.get("trip_id")}
    for t in trips:
        if t["severity"] >= REJECT_SEVERITY:
            t["label"] = "should_reject"
        elif t["trip_id"] in touched:
            t["label"] = "benign_fault"
        else:
            t["label"] = "clean"


def trips_frame(trips: list[dict]) -> pl.DataFrame:
    """One row per true trip."""
    if not trips:
        return pl.DataFrame(
            schema={"vehicle_id": pl.String, "trip_id": pl.String, "start_ts": UTC_US, "end_ts": UTC_US}
        )
    df = pl.DataFrame(trips, infer_schema_length=None)
    return df.with_columns(_ts("start_ts"), _ts("end_ts")).sort("vehicle_id", "start_ts")


def faults_frame(fault_rows: list[dict]) -> pl.DataFrame:
    """Every injected fault."""
    rows = [{**f, "file": f.get("file")} for f in fault_rows]
    if not rows:
        return pl.DataFrame(schema=FAULT_SCHEMA)
    df = pl.DataFrame(rows, infer_schema_length=None).rename({"start_s": "start_ts", "end_s": "end_ts"})
    df = df.with_columns(_ts("start_ts"), _ts("end_ts"))
    return df.select([pl.col(k).cast(t) for k, t in FAULT_SCHEMA.items()]).sort(
        "vehicle_id", "start_ts", "kind"
    )


def write_truth(truth: Path, trips: list[dict], fault_rows: list[dict], vehicles: list[dict]) -> None:
    """Write trips, faults and vehicles Parquet files."""
    truth.mkdir(parents=True, exist_ok=True)
    trips_frame(trips).write_parquet(truth / "trips.parquet")
    faults_frame(fault_rows).write_parquet(truth / "faults.parquet")
    pl.DataFrame(vehicles).write_parquet(truth / "vehicles.parquet")
