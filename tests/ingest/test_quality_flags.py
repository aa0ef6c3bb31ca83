"""Row-level quality: impossible values nulled and flagged by the vehicle's profile, days judged whole."""

from __future__ import annotations

from datetime import date

import numpy as np
import polars as pl
import pytest

from pipelines.ingest.derive import derive
from pipelines.ingest.lake import to_table
from pipelines.ingest.quality import FLAG, flag_shares
from pipelines.quality.telemetry import judge_partitions
from pipelines.vehicles import PROFILES, UNKNOWN, masses, profile_for_model, resolve

T0 = 1_500_000_000_000_000


def _day(power_kw: np.ndarray, speed: np.ndarray, ambient: np.ndarray) -> pl.DataFrame:
    n = len(power_kw)
    volts = np.full(n, 360.0)
    return pl.DataFrame(
        {
            "ts_us": T0 + np.arange(n, dtype=np.int64) * 1_000_000,
            "battery_voltage_v": volts,
            "battery_current_a": power_kw * 1000 / volts,
            "battery_power_kw": power_kw,
            "speed_can_kmh": speed,
            "soc_pct": np.full(n, 80.0),
            "ambient_c": ambient,
            "lat": np.full(n, np.nan),
            "lon": np.full(n, np.nan),
            "alt_m": np.full(n, np.nan),
            "gps_fix": np.zeros(n, bool),
            "source_trip": np.full(n, 1, np.int32),
        }
    )


def _judge(df: pl.DataFrame, profile: str) -> tuple[list, dict]:
    table = to_table(df.with_columns(pl.lit("v1").alias("vehicle_id"), pl.lit("leafspy").alias("source")), [])
    report = {"profile": profile}
    verdict = judge_partitions({("v1", date(2017, 7, 14)): table}, {("v1", date(2017, 7, 14)): report})
    return verdict.quarantined, flag_shares(table)


def test_profiles_by_model_and_data() -> None:
    assert profile_for_model("nissan_leaf_2012") is PROFILES["leaf_ze0_24"]
    assert profile_for_model("Leaf e+") is PROFILES["leaf_ze1_62"]
    assert profile_for_model("BMW i3 94Ah") is PROFILES["i3_94ah"]
    assert profile_for_model("Tesla Model 3") is None
    assert resolve(None, "tum_i3") == (PROFILES["i3_60ah"], "data")
    assert resolve(None, "leafspy", 176.0) == (PROFILES["leaf_ze1_62"], "data")
    assert resolve(None, "candump") == (UNKNOWN, "default")
    # unknown: never the 2012 Leaf's bounds
    assert UNKNOWN.power_bounds_kw[1] > 500 and UNKNOWN.speed_bounds_kmh[1] > 250


def test_mass_comes_from_the_profile_when_vehicle_toml_names_none(tmp_path) -> None:
    for name, toml in {"eplus": 'model = "Leaf e+"\n', "own": "mass_kg = 1234\n", "none": ""}.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "vehicle.toml").write_text(toml)
    assert masses(tmp_path) == {"eplus": PROFILES["leaf_ze1_62"].mass_kg, "none": 1700.0, "own": 1234.0}


def test_eplus_power_is_valid_for_its_profile_and_a_sentinel_row_costs_one_second() -> None:
    n = 600
    power = np.full(n, 40.0)
    power[100:160] = 155.0  # a Leaf e+ at full power: 150-158 kW are real
    speed = np.full(n, 5.0)
    speed[300:320] = -3.6  # reversing: a real, signed speed
    ambient = np.full(n, 18.0)
    ambient[400] = 95.0  # the sensor's sentinel
    df = derive(_day(power, speed, ambient), 1.0, True, PROFILES["leaf_ze1_62"])
    assert df["battery_power_kw"].null_count() == 0
    assert df["ambient_c"].null_count() == 1
    assert df["quality_flags"][400] == FLAG["ambient"] and (df["quality_flags"] != 0).sum() == 1
    # distance counts |v| (trapezoids of |speed| over 1 s steps)
    v = np.abs(speed)
    assert abs(df["step_distance_km"].sum() - float(((v[1:] + v[:-1]) / 2).sum()) / 3600) < 1e-9
    quarantined, shares = _judge(df, "leaf_ze1_62")
    assert quarantined == [] and shares["by_reason"] == {"ambient": round(1 / n, 6)}
    # 200 kW under the 2012 Leaf's profile: 60 s of impossible power nulled, the day still usable, and
    # the nulled seconds' energy taken from their neighbours (40 kW), not lost
    power[100:160] = 200.0
    ze0 = derive(_day(power, speed, ambient), 1.0, True, PROFILES["leaf_ze0_24"])
    assert ze0["battery_power_kw"].null_count() == 60
    assert ze0["step_energy_kwh"].sum() == pytest.approx(40.0 * (n - 1) / 3600)
    assert _judge(ze0, "leaf_ze0_24")[0] == []


def test_a_day_mostly_flagged_is_quarantined() -> None:
    n = 300
    power = np.full(n, 2000.0)  # impossible for any car on most seconds
    power[:100] = 20.0
    df = derive(_day(power, np.full(n, 50.0), np.full(n, 15.0)), 1.0, True, UNKNOWN)
    quarantined, shares = _judge(df, "unknown")
    assert shares["flagged_share"] > 0.6
    assert len(quarantined) == 1 and "quality_ok" in quarantined[0].reason


def test_a_day_with_no_speed_at_all_derives_null_speed_sources() -> None:
    """A damaged file can decode to power without any speed (fuzz: an MF4 bit flip): every second's
    speed source is null, not a crash."""
    n = 120
    df = derive(_day(np.full(n, 5.0), np.full(n, np.nan), np.full(n, 15.0)), 1.0, True, UNKNOWN)
    assert df.height == n and df["speed_source"].null_count() == n
