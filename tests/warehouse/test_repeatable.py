"""Two builds of the same lake give the same trips and segments to the bit (issue 14)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipelines.ingest.stage import ingest_vehicle_days
from pipelines.integrity import compare_homes
from pipelines.landing import days_with_data
from pipelines.warehouse import Warehouse, build_segments_range, build_trips_range

BUILDS = 3
THREADS = 4  # more threads than the machine's two cores: each build splits the sums differently


class _Quiet:
    def error(self, text: str) -> None:
        """Drop the message (the simulated faults are reported; not this test's subject)."""

    warning = info = error


@pytest.fixture(scope="module")
def week_lake(sim_week: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    home = tmp_path_factory.mktemp("repeat_lake")
    found = days_with_data(sim_week[0], home)
    ingest_vehicle_days(sim_week[0], home, dict(found), run_id="t", log=_Quiet())
    return home / "lake", dict(found)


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
