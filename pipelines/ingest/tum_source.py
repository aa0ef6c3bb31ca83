"""TUM trips as a telemetry source: absolute time from the overview sheet, one trip per file."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import polars as pl

from pipelines.ingest.errors import IngestError
from pipelines.ingest.tum import is_overview, read_overview, read_tum_trip, trip_name


def find_overview(vehicle_dir: Path) -> Path | None:
    """The overview sheet in the vehicle folder: ``Overview.xlsx`` preferred, else a CSV conversion."""
    cands = sorted(Path(vehicle_dir).rglob("*"), key=lambda p: (p.suffix.lower() != ".xlsx", p.name))
    for p in cands:
        if (
            p.is_file()
            and p.suffix.lower() in (".xlsx", ".csv")
            and "overview" in p.name.lower()
            and is_overview(p)
        ):
            return p
    for p in cands:
        if p.is_file() and p.suffix.lower() in (".xlsx", ".csv") and is_overview(p):
            return p
    return None


@lru_cache(maxsize=16)
def _overview_cached(path: Path, mtime_ns: int) -> pl.DataFrame:
    return read_overview(path)


def overview(vehicle_dir: Path) -> pl.DataFrame:
    """The overview sheet of the folder; raises :class:`IngestError` if there is none."""
    p = find_overview(vehicle_dir)
    if p is None:
        raise IngestError(
            "(vehicle folder)",
            "TUM i3 trip files have no absolute clock: expected the publisher's overview sheet "
            "(Overview.xlsx or overview.csv with Trip and Date columns) in the vehicle folder",
        )
    return _overview_cached(p, p.stat().st_mtime_ns)


def trip_start(path: Path, vehicle_dir: Path) -> tuple[int, int]:
    """(start UTC µs, trip index in the sheet) of one trip file."""
    ov = overview(vehicle_dir)
    name = trip_name(path)
    hit = ov.with_row_index("idx").filter(pl.col("trip") == name)
    if hit.height == 0:
        raise IngestError(
            Path(path).relative_to(vehicle_dir).as_posix(),
            f"trip {name!r} is not in the overview sheet; expected a row with Trip = {name}",
        )
    start = hit["start_utc"][0]
    return int(start.timestamp() * 1_000_000), int(hit["idx"][0])


def tum_span(path: Path, vehicle_dir: Path) -> tuple[int, int]:
    """UTC span of a trip file (start from the sheet, end from the last relative time)."""
    start, _ = trip_start(path, vehicle_dir)
    df = read_tum_trip(path)
    return start, start + int(float(df["time_s"].max()) * 1e6)  # type: ignore[arg-type]


def tum_samples(path: Path, vehicle_dir: Path) -> pl.DataFrame:
    """Raw rows with absolute ``ts_us``, power and ``source_trip``, ready for resampling."""
    start, idx = trip_start(path, vehicle_dir)
    df = read_tum_trip(path)
    return df.with_columns(
        (pl.lit(start) + (pl.col("time_s") * 1e6).round().cast(pl.Int64)).alias("ts_us"),
        (pl.col("battery_voltage_v") * pl.col("battery_current_a") / 1000).alias("battery_power_kw"),
        ((pl.col("heating_power_kw").fill_null(0) > 0) | (pl.col("aircon_power_kw").fill_null(0) > 0)).alias(
            "hvac_on"
        ),
        (pl.col("heating_power_kw") * 1000).alias("heater_power_w"),
        pl.lit(idx, dtype=pl.Int32).alias("source_trip"),
    )
