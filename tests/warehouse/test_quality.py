"""The GX suites for trips and segments, through the project's runner (pipelines.quality.gx)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipelines.warehouse import Warehouse, segments_frame, trips_frame

from .scenario import VEHICLE, D, build_days

gx = pytest.importorskip("pipelines.quality.gx")


@pytest.fixture
def frames(wh: Warehouse, lake: Path):
    build_days(wh, lake, [D])
    with wh.connect() as con:
        return trips_frame(con, VEHICLE, [D]), segments_frame(con, VEHICLE, [D])


def _failed(outcome) -> set[tuple[str, str | None]]:
    return {(f.expectation, f.column) for f in outcome.failures}


def test_suites_pass_on_good_data(frames) -> None:
    trips, segments = frames
    assert len(trips) == 6 and len(segments) > 0
    for df, name in ((trips, "trips"), (segments, "segments")):
        outcome = gx.validate_frame(df, name)
        assert outcome.success, outcome.report()


def test_trips_suite_catches_bad_rows(frames) -> None:
    trips, _ = frames
    bad = trips.copy()
    bad.loc[1, "trip_id"] = bad.loc[0, "trip_id"]
    bad.loc[2, "duration_h"] = 0.0
    bad.loc[3, "wh_per_km"] = 25_000.0  # a stuck current sample integrated over a lapse
    failed = _failed(gx.validate_frame(bad, "trips"))
    assert {
        ("expect_column_values_to_be_unique", "trip_id"),
        ("expect_column_values_to_be_between", "duration_h"),
        ("expect_column_values_to_be_between", "wh_per_km"),
    } <= failed


def test_segments_suite_catches_bad_rows(frames) -> None:
    _, segments = frames
    bad = segments.copy()
    bad.loc[1, ["trip_id", "segment_minutes", "segment_index"]] = bad.loc[
        0, ["trip_id", "segment_minutes", "segment_index"]
    ].values
    bad.loc[2, "segment_minutes"] = 3
    bad.loc[3, "duration_h"] = -0.01
    failed = _failed(gx.validate_frame(bad, "segments"))
    assert {
        ("expect_compound_columns_to_be_unique", "trip_id,segment_minutes,segment_index"),
        ("expect_column_values_to_be_in_set", "segment_minutes"),
        ("expect_column_values_to_be_between", "duration_h"),
    } <= failed
