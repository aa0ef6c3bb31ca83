"""Row-level quality: values a vehicle's profile calls impossible become null and are flagged on the row.

One out-of-range or sentinel value never costs a day: it is nulled (SOC slightly outside 0-100 is
clipped, a gauge's rounding), its bit is set in the row's ``quality_flags`` and counted in the day's
ingest report; the GX suite then judges whether the DAY is usable (``expectations/telemetry_1hz.json``).

The named bits of ``quality_flags`` (INT32) live here and only here (``docs/contracts.md`` §2).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.compute as pc

from pipelines.ingest.config import VehicleConfig
from pipelines.vehicles.profiles import VehicleProfile, resolve

# bit -> (name, what happened to the value)
FLAG_BITS: dict[int, tuple[str, str]] = {
    0: ("voltage", "battery_voltage_v outside the profile's pack range: nulled, and the power with it"),
    1: ("current", "battery_current_a outside the profile's current limits: nulled, and the power"),
    2: ("power", "battery_power_kw outside the profile's motor/charge limits (x2): nulled"),
    3: ("speed", "CAN speed outside -reverse..1.15 x top speed: nulled (signed reversing speeds are valid)"),
    4: ("ambient", "ambient_c outside -40..60 degC (a sensor sentinel, e.g. 95 degC): nulled"),
    5: ("soc", "soc_pct outside 0..100: clipped within 2 points, nulled beyond"),
    6: ("accel", "accel_mps2 outside +-8 m/s^2: nulled"),
    7: ("position_jump", "a GPS step longer than the speed allows (position_jump)"),
    8: ("speed_spike", "a GPS-implied speed far above the CAN's or above 200 km/h (speed_spike)"),
}
FLAG = {name: 1 << bit for bit, (name, _) in FLAG_BITS.items()}
AMBIENT_RANGE_C = (-40.0, 60.0)
SOC_CLIP_PCT = 2.0
ACCEL_LIMIT_MPS2 = 8.0


def day_profile(
    config: VehicleConfig, source: str | None, log_extra: dict[str, Any], pack_ah: float | None = None
) -> VehicleProfile:
    """The day's profile (``vehicle.toml`` model, else the data's evidence, else unknown), noted in the report."""
    profile, how = resolve(config.model, source, pack_ah)
    log_extra["profile"] = profile.name
    log_extra["profile_from"] = how
    return profile


def _outside(df: pl.DataFrame, column: str, lo: float, hi: float) -> np.ndarray:
    if column not in df.columns:
        return np.zeros(df.height, bool)
    x = df[column].cast(pl.Float64).to_numpy()  # null and NaN alike are NaN: never outside
    with np.errstate(invalid="ignore"):
        return ~np.isnan(x) & ((x < lo) | (x > hi))


def apply_bounds(df: pl.DataFrame, profile: VehicleProfile) -> tuple[pl.DataFrame, np.ndarray]:
    """Null (or clip) the values ``profile`` calls impossible; the flags of each row (before derive)."""
    flags = np.zeros(df.height, np.int32)
    bad_v = _outside(df, "battery_voltage_v", *profile.voltage_bounds)
    bad_i = _outside(df, "battery_current_a", *profile.current_bounds_a)
    bad_p = _outside(df, "battery_power_kw", *profile.power_bounds_kw)
    bad_s = _outside(df, "speed_can_kmh", *profile.speed_bounds_kmh)
    bad_t = _outside(df, "ambient_c", *AMBIENT_RANGE_C)
    bad_soc = _outside(df, "soc_pct", 0.0, 100.0)
    for mask, name in ((bad_v, "voltage"), (bad_i, "current"), (bad_p, "power"), (bad_s, "speed"),
                       (bad_t, "ambient"), (bad_soc, "soc")):  # fmt: skip
        flags |= np.where(mask, FLAG[name], 0).astype(np.int32)
    if not flags.any():
        return df, flags

    def null_where(column: str, mask: np.ndarray) -> pl.Expr:
        return pl.when(pl.lit(pl.Series(mask))).then(None).otherwise(pl.col(column)).alias(column)

    power_bad = bad_v | bad_i | bad_p
    updates = [
        null_where("battery_voltage_v", bad_v),
        null_where("battery_current_a", bad_i),
        null_where("battery_power_kw", power_bad),
    ]
    updates += [
        null_where(c, m) for c, m in (("speed_can_kmh", bad_s), ("ambient_c", bad_t)) if c in df.columns
    ]
    if "soc_pct" in df.columns:
        soc = pl.col("soc_pct")
        lo, hi = -SOC_CLIP_PCT, 100.0 + SOC_CLIP_PCT
        updates.append(
            pl.when(soc.is_between(lo, hi)).then(soc.clip(0.0, 100.0)).otherwise(None).alias("soc_pct")
        )
    return df.with_columns(updates), flags


def flag_derived(
    flags: np.ndarray, accel: np.ndarray, position_jump: np.ndarray, speed_spike: np.ndarray
) -> np.ndarray:
    """Add the derived columns' bits (accel beyond the limit, the GPS flags) to the rows' flags."""
    with np.errstate(invalid="ignore"):
        bad_a = ~np.isnan(accel) & (np.abs(accel) > ACCEL_LIMIT_MPS2)
    out = flags | np.where(bad_a, FLAG["accel"], 0) | np.where(position_jump, FLAG["position_jump"], 0)
    return (out | np.where(speed_spike, FLAG["speed_spike"], 0)).astype(np.int32)


def flag_shares(table: pa.Table) -> dict[str, Any]:
    """Seconds flagged, any reason and by reason, as shares of the day's rows (the ingest report's)."""
    n = table.num_rows
    if not n or "quality_flags" not in table.column_names:
        return {"seconds_flagged": 0, "flagged_share": 0.0, "by_reason": {}}
    flags = table["quality_flags"].fill_null(0)
    counts = {
        name: int(
            pc.sum(pc.not_equal(pc.bit_wise_and(flags, pa.scalar(1 << bit, pa.int32())), 0)).as_py() or 0
        )
        for bit, (name, _) in FLAG_BITS.items()
    }
    flagged = int(pc.sum(pc.not_equal(flags, 0)).as_py() or 0)
    return {
        "seconds_flagged": flagged,
        "flagged_share": flagged / n,
        "by_reason": {k: round(v / n, 6) for k, v in counts.items() if v},
    }


def describe_bits() -> Mapping[str, str]:
    """``name (bit value)`` -> what happened, for the schema's metadata and the docs."""
    return {f"{name} ({1 << bit})": what for bit, (name, what) in FLAG_BITS.items()}
