"""Two builds of the same lake give the same trips and segments to the bit (issue 14)."""

from __future__ import annotations

from pathlib import Path

from pipelines.integrity import compare_homes
from pipelines.warehouse import Warehouse, build_segments_range, build_trips_range

from .conftest import Quiet

BUILDS = 3
THREADS = 4  # more threads than the machine's two cores: each build splits the sums differently


def _build(home: Path, lake: Path, days: dict) -> None:
    wh = Warehouse(home)
    with wh.connect() as con:
        con.execute(f"SET threads = {THREADS}")
        for vehicle_id, vehicle_days in days.items():
            build_trips_range(con, lake, vehicle_id, vehicle_days, "Europe/Brussels")
            build_segments_range(con, lake, vehicle_id, vehicle_days)
        # The builds' one-thread sections hand the connection back as they found it.
        assert con.execute("SELECT current_setting('threads')").fetchone()[0] == THREADS
    wh.publish()


def test_rebuilds_are_identical_to_the_bit(week_lake: tuple[Path, dict], tmp_path: Path) -> None:
    lake, days = week_lake
    homes = [tmp_path / f"build{i}" for i in range(BUILDS)]
    for home in homes:
        _build(home, lake, days)
    for other in homes[1:]:
        result = compare_homes(homes[0], other, ("trips", "segments"))
        assert result["trips"][0] > 10 and result["segments"][0] > 100
        assert {t: d for t, (_, _, d) in result.items()} == {"trips": 0, "segments": 0}


def _models(home: Path) -> None:
    from pipelines import settings
    from pipelines.models.stage import run_models_stage

    run_models_stage(
        home,
        settings.expectations_dir() / "screening_decisions.toml",
        run_id="t",
        code_version="t",
        log=Quiet(),
        masses={},
    )


def test_model_tables_do_not_depend_on_the_order_rows_were_written(
    week_lake: tuple[Path, dict], tmp_path: Path
) -> None:
    # Vehicles built in parallel and shard-day runs land their rows in the order they finish; the
    # fits must see the same rows in the same order whatever that was.
    lake, days = week_lake
    homes = [tmp_path / "written_in_order", tmp_path / "written_reversed"]
    for home in homes:
        _build(home, lake, days)
    wh = Warehouse(homes[1])
    with wh.connect() as con:
        for table, key in (("trips", "trip_id"), ("segments", "trip_id, segment_minutes, segment_index")):
            con.execute(
                f"CREATE TEMP TABLE shuffled AS SELECT * FROM {table} ORDER BY {key.replace(',', ' DESC,')} DESC"
            )
            con.execute(f"DELETE FROM {table}")
            con.execute(f"INSERT INTO {table} SELECT * FROM shuffled")
            con.execute("DROP TABLE shuffled")
    wh.publish()
    for home in homes:
        _models(home)
    result = compare_homes(homes[0], homes[1], ("coefficients", "predictions", "screening", "accuracy"))
    assert result["predictions"][0] > 100
    assert {t: d for t, (_, _, d) in result.items()} == dict.fromkeys(result, 0)


def _build_in_batches(home: Path, lake: Path, days: dict, batch_days: int) -> None:
    wh = Warehouse(home)
    with wh.connect() as con:
        for vehicle_id, vehicle_days in days.items():
            build_trips_range(con, lake, vehicle_id, vehicle_days, "Europe/Brussels", batch_days=batch_days)
            build_segments_range(con, lake, vehicle_id, vehicle_days, batch_days=batch_days)
    wh.publish()


def test_rows_do_not_depend_on_the_days_built_with_them(week_lake: tuple[Path, dict], tmp_path: Path) -> None:
    # A range is built a batch of days at a time (bounded memory), a daily run reads two days, a
    # backfill all of them: a trip's sums must not depend on which days shared its SQL pass (they did
    # through running sums from the pass's first row and the order an aggregate took its rows in).
    lake, days = week_lake
    homes = {size: tmp_path / f"batch{size}" for size in (1, 2, 7)}
    for size, home in homes.items():
        _build_in_batches(home, lake, days, size)
    for size in (1, 2):
        result = compare_homes(homes[7], homes[size], ("trips", "segments"))
        assert result["trips"][0] > 10 and result["segments"][0] > 100
        assert {t: d for t, (_, _, d) in result.items()} == {"trips": 0, "segments": 0}, size
