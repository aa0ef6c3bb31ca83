"""Trip detection and trip regressors against the synthetic scenario (known trips, Python reference)."""

from __future__ import annotations

from dataclasses import replace
from datetime import UTC, date, datetime
from pathlib import Path

import pytest

from pipelines.quality import quarantine
from pipelines.warehouse import TripRules, Warehouse, build_trips, build_trips_range

from .scenario import D_NEXT, D_PREV, TZ, VEHICLE, D, Scenario
from .synth import Timeline, assert_same_rows, reference_trip


def _trips(con, day: date | None = None) -> dict[str, dict]:
    cur = con.execute(
        "SELECT * FROM trips" + (" WHERE date = $d" if day else "") + " ORDER BY start_ts",
        {"d": day} if day else None,
    )
    cols = [c[0] for c in cur.description]
    return {r[0]: dict(zip(cols, r, strict=True)) for r in cur.fetchall()}


def test_detects_exactly_the_constructed_trips(wh: Warehouse, lake: Path, scenario: Scenario) -> None:
    with wh.connect() as con:
        n = build_trips(con, lake, VEHICLE, D, TZ)
        got = _trips(con)
    want = [e for e in scenario.expected if e.day == D]
    # Pre-conditioning, the 20 s crawl, the charge (with its 3 km/h glitches) are not trips; the 16 min
    # standstill, the 700 s gap and midnight split as constructed; X (from D-1) is not a D trip.
    assert [e.label for e in want] == ["A", "B1", "B2", "G1", "G2", "C"]
    assert n == len(want) == len(got)
    for e in want:
        row = got[scenario.trip_id(e.label)]
        assert (row["start_ts"], row["end_ts"], row["date"]) == (e.start, e.end, D), e.label


@pytest.mark.parametrize("label", ["A", "B1", "B2", "G1", "G2", "C"])
def test_trip_values_match_reference(wh: Warehouse, lake: Path, scenario: Scenario, label: str) -> None:
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        row = _trips(con)[scenario.trip_id(label)]
    e = scenario.by_label(label)
    ref = reference_trip(scenario.tl.rows, e.start, e.end)
    for key, want in ref.items():
        assert row[key] == pytest.approx(want, rel=1e-9, abs=1e-12), (label, key)
    assert 0 <= row["hvac_share"] <= 1 and row["speed_source"] == "can"


def test_trip_a_evidence_and_hand_values(wh: Warehouse, lake: Path, scenario: Scenario) -> None:
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        a = _trips(con)[scenario.trip_id("A")]
    # One 11 s lapse; 20 s without fix; one jump, one spike; 5 s at 300 of 760 frames.
    assert (a["lapse_count"], a["longest_lapse_s"]) == (1, 11.0)
    assert (a["gps_loss_s"], a["position_jumps"], a["speed_spikes"]) == (20, 1, 1)
    assert a["dropped_frames"] == 5 * (760 - 300)
    # Climb 300 s x 0.1 m, descent 200 s x 0.2 m; climbing row after the lapse counts its own step.
    assert a["climb_m"] == pytest.approx(30.0) and a["descent_m"] == pytest.approx(40.0)
    # Speed steps: ramps 0->36, 36->0, 0->54, 54->0 (v^2 in (km/h)^2): the trip starts and ends standing.
    assert a["kinetic_pos"] == pytest.approx(36**2 + 54**2)
    assert a["kinetic_neg"] == pytest.approx(36**2 + 54**2)
    assert a["cmf"] == pytest.approx(a["kinetic"] / a["distance_km"] / 12960)
    # Regen: both ramps down brake with negative power; the share is regen / traction.
    assert a["regen_kwh"] > 0 and a["regen_share"] == pytest.approx(a["regen_kwh"] / a["traction_kwh"])
    assert a["energy_kwh"] == pytest.approx(a["traction_kwh"] - a["regen_kwh"])
    assert a["aux"] == pytest.approx(abs(20 - 5.0) * a["hvac_share"] * a["duration_h"])


def test_midnight_trips_stay_whole_and_belong_to_their_start_day(
    wh: Warehouse, lake: Path, scenario: Scenario
) -> None:
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D_PREV, TZ)
        build_trips(con, lake, VEHICLE, D, TZ)
        trips = _trips(con)
    x, c = scenario.by_label("X"), scenario.by_label("C")
    assert trips[scenario.trip_id("X")]["date"] == D_PREV and trips[scenario.trip_id("X")]["end_ts"] == x.end
    assert trips[scenario.trip_id("C")]["end_ts"] == c.end  # read from D+1's partition
    ref = reference_trip(scenario.tl.rows, c.start, c.end)
    assert trips[scenario.trip_id("C")]["energy_kwh"] == pytest.approx(ref["energy_kwh"], rel=1e-12)
    # No fragment of X starts at D's midnight.
    assert sum(t["vehicle_id"] == VEHICLE for t in trips.values()) == 7


def test_rerun_replaces_and_keeps_ids(wh: Warehouse, lake: Path, scenario: Scenario) -> None:
    with wh.connect() as con:
        first = build_trips(con, lake, VEHICLE, D, TZ)
        ids = set(_trips(con))
        con.execute(
            "INSERT INTO trip_notes (trip_id, note) VALUES ($t, 'checked')", {"t": scenario.trip_id("A")}
        )
        second = build_trips(con, lake, VEHICLE, D, TZ)
        assert first == second
        assert set(_trips(con)) == ids
        assert con.execute("SELECT count(*) FROM trips").fetchone()[0] == first
        # The note still joins to its trip.
        assert con.execute("SELECT count(*) FROM trip_notes JOIN trips USING (trip_id)").fetchone()[0] == 1


def test_range_equals_day_by_day(wh: Warehouse, lake: Path, home: Path) -> None:
    days = [D_PREV, D, D_NEXT]
    with wh.connect() as con:
        n_range = build_trips_range(con, lake, VEHICLE, days, TZ)
        by_range = con.execute("SELECT * FROM trips ORDER BY trip_id").fetchall()
    other = Warehouse(home / "other")
    with other.connect() as con:
        n_days = sum(build_trips(con, lake, VEHICLE, d, TZ) for d in days)
        by_day = con.execute("SELECT * FROM trips ORDER BY trip_id").fetchall()
    assert n_range == n_days == 10
    assert_same_rows(by_range, by_day)


def test_source_trip_change_splits(wh: Warehouse, lake: Path, scenario: Scenario) -> None:
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D_NEXT, TZ)
        got = _trips(con)
    assert set(got) == {scenario.trip_id(x) for x in ("E", "F1", "F2")}


def test_quarantine_and_missing_partitions(wh: Warehouse, lake: Path) -> None:
    with wh.connect() as con:
        assert build_trips(con, lake, VEHICLE, D, TZ) == 6
        quarantine.update(lake, validated=[], entries=[quarantine.QuarantineEntry(VEHICLE, D, "test")])
        # Rebuilding a quarantined day removes its trips (and nothing else).
        assert build_trips(con, lake, VEHICLE, D, TZ) == 0
        assert con.execute("SELECT count(*) FROM trips").fetchone()[0] == 0
        # A day with no partition at all, or an unknown vehicle: nothing, no error.
        assert build_trips(con, lake, VEHICLE, date(2030, 1, 1), TZ) == 0
        assert build_trips(con, lake, "nobody", D, TZ) == 0


def test_thresholds_are_parameters(wh: Warehouse, lake: Path) -> None:
    with wh.connect() as con:
        # With a 20 min standstill rule B1 and B2 (16 min apart) become one trip.
        n = build_trips(con, lake, VEHICLE, D, TZ, rules=TripRules(standstill_s=1200))
        assert n == 5
        # Raising the minimum distance above every trip removes them all.
        assert build_trips(con, lake, VEHICLE, D, TZ, rules=TripRules(min_distance_km=100)) == 0


def test_failed_write_leaves_day_untouched(
    wh: Warehouse, lake: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pipelines.warehouse.build as build

    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        before = con.execute("SELECT * FROM trips ORDER BY trip_id").fetchall()
        real = build.run_sql

        def failing(con_, name, params=None):
            if name == "trips_write":
                real(con_, name, params)
                raise RuntimeError("crash after delete+insert, before commit")
            return real(con_, name, params)

        monkeypatch.setattr(build, "run_sql", failing)
        with pytest.raises(RuntimeError):
            build_trips(con, lake, VEHICLE, D, TZ)
        assert con.execute("SELECT * FROM trips ORDER BY trip_id").fetchall() == before


def test_idle_with_climate_and_a_lapse_keep_their_energy(wh: Warehouse, tmp_path: Path) -> None:
    """Heating before leaving and after arriving belongs to the trip; a 2 min lapse (which ingest
    leaves empty) is bridged from both sides, so the trip's energy is the whole log's."""
    tl = Timeline(VEHICLE, datetime(2024, 1, 15, 6, 0, tzinfo=UTC), TZ)
    tl.stand(240, power=3.0, hvac=True)
    tl.ramp(0, 50, 10, power=20, hvac=True)
    tl.drive(300, 50, 12, hvac=True)
    tl.off(120)  # a 121 s step: beyond ingest's 60 s, below the 600 s gap
    tl.drive(300, 50, 12, hvac=True)
    tl.ramp(50, 0, 10, power=-10, hvac=True)
    tl.stand(180, power=2.5, hvac=True)
    lake = tmp_path / "lake"
    tl.write(lake)
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        (trip,) = _trips(con).values()
    first, last = tl.rows[0].ts, tl.rows[-1].ts
    assert (trip["start_ts"], trip["end_ts"]) == (first, last)
    ref = reference_trip(tl.rows, first, last)
    idle_kwh = (240 * 3.0 + 180 * 2.5) / 3600
    lapse_kwh = 12 * 121 / 3600
    assert ref["energy_kwh"] > idle_kwh + lapse_kwh
    assert trip["energy_kwh"] == pytest.approx(ref["energy_kwh"], rel=1e-9)
    assert trip["distance_km"] == pytest.approx(ref["distance_km"], rel=1e-9)
    # The paper's driving time for the mean speed; the whole span for the climate's aux term.
    assert trip["mean_speed_kmh"] == pytest.approx(ref["mean_speed_kmh"], rel=1e-9)
    assert trip["duration_h"] == pytest.approx((last - first).total_seconds() / 3600)


@pytest.mark.parametrize("seconds", [8, 150])
def test_lapse_energy_comes_from_the_battery_count(wh: Warehouse, tmp_path: Path, seconds: int) -> None:
    """A lapse over a hard acceleration: the trapezoid of its two ends (12 kW) misses most of it; the
    SOC the pack counted (0.1 % steps) gives it back, so the trip's energy is the truth's within 1 %."""
    tl = Timeline(VEHICLE, datetime(2024, 1, 15, 6, 0, tzinfo=UTC), TZ, kwh_per_soc_pct=0.22)
    tl.ramp(0, 50, 10, power=20)
    for k in range(4):  # varied driving, so the SOC steps fall at irregular seconds
        tl.drive(60 + 17 * k, 50 + 5 * k, 10 + 3 * k)
    tl.drive(5, 60, 12)
    tl.lapse([40.0 + 5 * (i % 3) for i in range(seconds)])  # accelerating hard, unlogged
    for k in range(4):
        tl.drive(50 + 23 * k, 70 - 5 * k, 14 - 2 * k)
    tl.ramp(50, 0, 10, power=-10)
    lake = tmp_path / "lake"
    tl.write(lake)
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        (trip,) = _trips(con).values()
    trapezoid = reference_trip(tl.rows, tl.rows[0].ts, tl.rows[-1].ts)["energy_kwh"]
    lapse_kwh = tl.true_kwh - trapezoid
    assert lapse_kwh > 0.02 * tl.true_kwh  # the trapezoid alone would be far off
    assert trip["energy_kwh"] == pytest.approx(tl.true_kwh, rel=0.01)
    # Without SOC the same trip keeps the trapezoid: nothing is invented.
    flat = Timeline(VEHICLE, tl.start, TZ, rows=[replace(r, soc_pct=80.0) for r in tl.rows])
    lake_flat = tmp_path / "flat"
    flat.write(lake_flat)
    with wh.connect() as con:
        build_trips(con, lake_flat, VEHICLE, D, TZ)
        (trip,) = _trips(con).values()
    assert trip["energy_kwh"] == pytest.approx(trapezoid, rel=1e-9)
