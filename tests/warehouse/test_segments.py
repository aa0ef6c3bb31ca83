"""Segments: block boundaries, partial flags, micro regressors, and the sum-to-trip check."""

from __future__ import annotations

import itertools
import math
from datetime import timedelta
from pathlib import Path

import pytest

from pipelines.warehouse import (
    Warehouse,
    build_segments,
    build_trips,
    segments_sum_to_trips,
)

from .scenario import D_NEXT, D_PREV, TZ, VEHICLE, D, Scenario, build_days
from .synth import assert_same_rows, reference_trip


@pytest.fixture
def built(wh: Warehouse, lake: Path):
    with wh.connect() as con:
        build_trips(con, lake, VEHICLE, D, TZ)
        n = build_segments(con, lake, VEHICLE, D)
        yield con, n


def test_blocks_tile_each_trip(built) -> None:
    con, n = built
    trips = con.execute("SELECT trip_id, start_ts, end_ts FROM trips").fetchall()
    total = 0
    for trip_id, start, end in trips:
        secs = (end - start).total_seconds()
        for minutes in (2, 5, 10):
            rows = con.execute(
                "SELECT segment_index, start_ts, end_ts, partial, duration_h FROM segments"
                " WHERE trip_id = $t AND segment_minutes = $m ORDER BY segment_index",
                {"t": trip_id, "m": minutes},
            ).fetchall()
            total += len(rows)
            assert [r[0] for r in rows] == list(range(math.ceil(secs / (minutes * 60))))
            assert rows[0][1] == start and rows[-1][2] == end
            for a, b in itertools.pairwise(rows):
                assert a[2] == b[1]  # contiguous
                assert not a[3] and a[4] * 3600 == pytest.approx(minutes * 60, abs=11)  # A's lapse
            assert rows[-1][3] == (secs % (minutes * 60) != 0)
    assert total == n > 0


def test_segments_sum_to_their_trip(built) -> None:
    con, _ = built
    assert segments_sum_to_trips(con) == []


def test_check_catches_a_missing_or_altered_segment(built) -> None:
    con, _ = built
    # Trip A, which starts with its pre-conditioning at 06:00 UTC.
    con.execute(
        "DELETE FROM segments WHERE segment_minutes = 5 AND segment_index = 1 AND trip_id LIKE '%060000Z'"
    )
    con.execute(
        "UPDATE segments SET energy_kwh = energy_kwh + 0.01 WHERE segment_minutes = 2 AND segment_index = 0"
    )
    bad = segments_sum_to_trips(con)
    assert {(r["segment_minutes"], r["quantity"]) for r in bad} >= {(5, "distance_km"), (2, "energy_kwh")}
    assert {r["segment_minutes"] for r in bad if r["quantity"] == "energy_kwh"} == {2, 5}


def test_block_values_match_reference(built, scenario: Scenario) -> None:
    con, _ = built
    a = scenario.by_label("A")
    rows = con.execute(
        "SELECT segment_index, distance_km, energy_kwh, traction_kwh, regen_kwh, kinetic_pos, kinetic_neg,"
        " climb_m, descent_m, aero, cmf_pos, cmf_neg, partial FROM segments"
        " WHERE trip_id = $t AND segment_minutes = 2 ORDER BY segment_index",
        {"t": scenario.trip_id("A")},
    ).fetchall()
    for idx, dist, e, trac, regen, kp, kn, climb, desc, aero, cmf_pos, cmf_neg, _partial in rows:
        lo = a.start + timedelta(seconds=120 * idx)
        hi = min(a.start + timedelta(seconds=120 * (idx + 1)), a.end)
        # The block's steps are the rows lo < ts <= hi; the reference sums the steps after the row
        # just before the block's first row, which is the same set.
        first = min(r.ts for r in scenario.tl.rows if lo < r.ts <= hi)
        prev = max(r.ts for r in scenario.tl.rows if r.ts < first)
        ref = reference_trip(scenario.tl.rows, prev, hi)
        for got, key in [
            (dist, "distance_km"),
            (e, "energy_kwh"),
            (trac, "traction_kwh"),
            (regen, "regen_kwh"),
            (kp, "kinetic_pos"),
            (kn, "kinetic_neg"),
            (climb, "climb_m"),
            (desc, "descent_m"),
            (aero, "aero"),
        ]:
            assert got == pytest.approx(ref[key], rel=1e-9, abs=1e-12), (idx, key)
        if dist > 0:
            assert cmf_pos == pytest.approx(kp / dist / 12960) and cmf_neg == pytest.approx(kn / dist / 12960)


def test_one_pass_equals_separate_builds(wh: Warehouse, lake: Path, home: Path) -> None:
    """The assets' path (all days of a run in one SQL pass per table) equals day-by-day builds."""
    days = [D_PREV, D, D_NEXT]
    trips_result, segments_result = build_days(wh, lake, days)
    n_trips, n_segments = trips_result.written, segments_result.written
    assert segments_result.offending == [] and segments_result.validation.success
    with wh.connect() as con:
        one = (
            con.execute("SELECT * FROM trips ORDER BY ALL").fetchall(),
            con.execute("SELECT * FROM segments ORDER BY ALL").fetchall(),
        )
        assert segments_sum_to_trips(con) == []
    other = Warehouse(home / "other")
    with other.connect() as con:
        for d in days:
            build_trips(con, lake, VEHICLE, d, TZ)
            build_segments(con, lake, VEHICLE, d)
        two = (
            con.execute("SELECT * FROM trips ORDER BY ALL").fetchall(),
            con.execute("SELECT * FROM segments ORDER BY ALL").fetchall(),
        )
    assert (n_trips, n_segments) == (len(one[0]), len(one[1]))
    assert_same_rows(one[0], two[0])
    assert_same_rows(one[1], two[1])


def test_rerun_segments_no_duplicates(built, lake: Path) -> None:
    con, n = built
    assert build_segments(con, lake, VEHICLE, D) == n
    assert con.execute("SELECT count(*) FROM segments").fetchone()[0] == n
