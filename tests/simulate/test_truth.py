"""Truth against the physics and against the telemetry decoded from the files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest

from .helpers import detect_trips, telemetry_1hz


def _trips(truth: Path) -> pl.DataFrame:
    return pl.read_parquet(truth / "trips.parquet")


def test_energy_conservation(clean_sim) -> None:
    """∫V·I equals wheel work + drivetrain losses + auxiliaries + HVAC; ∫OCV·I adds the pack's I²R."""
    t = _trips(clean_sim[1])
    parts = t["wheel_kwh"] + t["drivetrain_loss_kwh"] + t["aux_kwh"] + t["hvac_kwh"]
    assert np.allclose(t["energy_kwh"], parts, rtol=1e-9, atol=1e-9)
    assert np.allclose(t["chemical_kwh"], t["energy_kwh"] + t["battery_loss_kwh"], rtol=1e-9, atol=1e-9)
    assert np.allclose(t["energy_kwh"], t["traction_kwh"] - t["regen_kwh"], rtol=1e-9, atol=1e-9)
    assert (t["drivetrain_loss_kwh"] > 0).all() and (t["battery_loss_kwh"] > 0).all()
    assert (t["friction_brake_kwh"] >= 0).all()


def test_regen_share(clean_sim) -> None:
    """Regenerated share per trip: about 15 % on average, never above 45 %."""
    t = _trips(clean_sim[1])
    share = t["regen_kwh"] / t["traction_kwh"]
    assert 0.08 <= share.mean() <= 0.22
    assert share.max() <= 0.45


def test_plausible_use(clean_sim) -> None:
    t = _trips(clean_sim[1])
    whkm = t["energy_kwh"].sum() / t["distance_km"].sum() * 1000
    assert 120 <= whkm <= 230  # mixed real use, spring
    assert t.height >= 20 and t["driver"].n_unique() >= 2 and t["route"].n_unique() >= 5
    assert (t["end_ts"] > t["start_ts"]).all() and t["trip_id"].is_unique().all()
    assert set(t["label"]) == {"clean"}


def test_trip_rule_recovers_truth_from_telemetry(clean_sim) -> None:
    """The documented rule applied to decoded 1 Hz telemetry finds exactly the true trips."""
    landing, truth, _ = clean_sim
    tel = telemetry_1hz(landing / "leaf01")
    found = detect_trips(tel)
    t = _trips(truth).sort("start_ts")
    expected = list(
        zip(t["start_ts"].dt.epoch("s").to_list(), t["end_ts"].dt.epoch("s").to_list(), strict=True)
    )
    assert found == expected


def test_truth_matches_integrated_telemetry(clean_sim) -> None:
    """Energy and distance integrated from the files agree with the truth (quantisation only)."""
    landing, truth, _ = clean_sim
    tel = telemetry_1hz(landing / "leaf01")
    ts = tel["ts"].to_numpy()
    pw, v = tel["power_w"].to_numpy(), tel["speed_kmh"].to_numpy() / 3.6
    t = _trips(truth)
    for row in t.iter_rows(named=True):
        sel = (ts >= row["start_ts"].timestamp()) & (ts <= row["end_ts"].timestamp())
        e = np.sum((pw[sel][1:] + pw[sel][:-1]) / 2) / 3.6e6
        d = np.sum((v[sel][1:] + v[sel][:-1]) / 2) / 1000
        assert e == pytest.approx(row["energy_kwh"], rel=0.01, abs=0.01)
        assert d == pytest.approx(row["distance_km"], rel=0.002)


def test_regen_never_above_its_cap(clean_sim) -> None:
    tel = telemetry_1hz(clean_sim[0] / "leaf01").drop_nulls(["power_w", "charge_lim_kw"])
    charge_kw = -tel["power_w"] / 1000.0
    # one 0.5 A / 0.5 V / 0.25 kW step of quantisation
    assert (charge_kw <= tel["charge_lim_kw"] + 0.5).all()
    assert (charge_kw > 1.0).any()  # it does regenerate


def test_faults_and_labels(faulty_sim) -> None:
    """Severity decides the label; near-threshold cases exist on both sides; lapses are common."""
    _, truth, _ = faulty_sim
    t = _trips(truth)
    f = pl.read_parquet(truth / "faults.parquet")
    rej = t.filter(pl.col("label") == "should_reject")
    assert rej.height >= 2 and (rej["severity"] >= 0.2).all()
    others = t.filter(pl.col("label") != "should_reject")
    assert (others["severity"] < 0.2).all()
    assert ((t["severity"] > 0.14) & (t["severity"] < 0.2)).any()  # just below the threshold
    assert ((t["severity"] >= 0.2) & (t["severity"] < 0.27)).any()  # just above it
    lapsed = f.filter(pl.col("kind") == "time_lapse")["trip_id"].n_unique() / t.height
    assert 0.55 <= lapsed <= 0.98  # the paper: 70-85 % of trips
    kinds = set(f["kind"])
    for k in (
        "time_lapse",
        "gps_loss",
        "bad_crc",
        "corrupt_line",
        "duplicate_frame",
        "out_of_order",
        "stuck_counter",
        "nmea_bad_checksum",
        "empty_file",
    ):
        assert k in kinds
    assert (f["end_ts"] >= f["start_ts"]).all()
    assert f.filter(pl.col("kind") == "time_lapse")["trip_id"].null_count() == 0


def test_severity_is_the_error_a_pipeline_makes(faulty_sim) -> None:
    """For badly corrupted trips, integrating the files misses the truth by about the stated severity."""
    landing, truth, _ = faulty_sim
    tel = telemetry_1hz(landing / "leaf01")
    ts, pw = tel["ts"].to_numpy(), tel["power_w"].to_numpy()
    v = tel["speed_kmh"].to_numpy() / 3.6
    rej = _trips(truth).filter(pl.col("label") == "should_reject")
    for row in rej.iter_rows(named=True):
        sel = (ts >= row["start_ts"].timestamp()) & (ts <= row["end_ts"].timestamp()) & np.isfinite(pw)
        dt = np.diff(ts[sel])
        e = np.sum((pw[sel][1:] + pw[sel][:-1]) / 2 * dt) / 3.6e6
        d = np.sum((v[sel][1:] + v[sel][:-1]) / 2 * dt) / 1000
        sev = max(
            abs(e - row["energy_kwh"]) / max(abs(row["energy_kwh"]), 0.3),
            abs(d - row["distance_km"]) / max(row["distance_km"], 1.0),
        )
        assert sev == pytest.approx(row["severity"], abs=0.03)
