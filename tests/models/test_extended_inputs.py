"""The extended model's trip inputs, computed by the warehouse SQL, against a hand computation.

A small lake (tests/warehouse/synth.Timeline): one car commuting between two parking places, home
(40 m) and work (70 m), three days, six trips. Each trip's raw GPS altitude carries its own constant
error (as a fix does within a minute, and not between days); the charge limit caps regeneration for
a known number of seconds; the climate is on at 5 °C. Then every input is known by hand: place
altitudes (the mean of their visits), net elevation, park time, warm-up, regen cap share, heating.
"""

from __future__ import annotations

import math
from datetime import UTC, date, datetime, timedelta
from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from pipelines.warehouse import Warehouse, build_trips_range
from tests.warehouse.synth import Timeline

VEHICLE, TZ = "ext01", "Europe/Brussels"
PLACES = {"home": (50.80, 4.30, 40.0), "work": (50.85, 4.40, 70.0)}
GPS_ERROR = [4.0, -3.0, 2.0, -1.0, 5.0, -6.0]  # m, one per trip (its start and end)
CAPPED_S = [0, 100, 300, 0, 50, 200]  # seconds of each trip's drive with the charge limit below 15 kW
STAND_S, DRIVE_S = 30, 300


def _scenario(lake: Path) -> list[dict]:
    """Write the lake; return each trip's timing and places."""
    tl = Timeline(VEHICLE, datetime(2013, 6, 3, 6, 0, tzinfo=UTC), ambient_c=5.0)
    trips = []
    for k in range(6):
        src, dst = ("home", "work") if k % 2 == 0 else ("work", "home")
        tl.alt_m = PLACES[src][2]
        start = tl.t
        tl.stand(STAND_S, power=0.5, hvac=True)
        drive_start = tl.t
        climb = (PLACES[dst][2] - PLACES[src][2]) / DRIVE_S
        tl.drive(DRIVE_S, speed=36.0, power=8.0, climb_mps=climb, hvac=True)
        drive_end = tl.t - timedelta(seconds=1)
        tl.stand(STAND_S, power=0.5, hvac=True)
        end = tl.t - timedelta(seconds=1)
        trips.append(
            {"k": k, "src": src, "dst": dst, "start": start, "end": end, "drive": (drive_start, drive_end)}
        )
        tl.off(9 * 3600 if k % 2 == 0 else 15 * 3600 - 2 * (2 * STAND_S + DRIVE_S))
    files = tl.write(lake)
    for path in files:  # positions, raw GPS altitude and charge limit per row, from the trip it belongs to
        table = pq.read_table(path)
        ts = table.column("ts").to_pylist()
        lat, lon, alt, limit = [], [], table.column("alt_m").to_pylist(), []
        for i, t in enumerate(ts):
            trip = next(x for x in trips if x["start"] <= t <= x["end"])
            (a_lat, a_lon, _), (b_lat, b_lon, _) = PLACES[trip["src"]], PLACES[trip["dst"]]
            d0, d1 = trip["drive"]
            f = min(max((t - d0).total_seconds() / (d1 - d0).total_seconds(), 0.0), 1.0)
            lat.append(a_lat + f * (b_lat - a_lat))
            lon.append(a_lon + f * (b_lon - a_lon))
            alt[i] += GPS_ERROR[trip["k"]]
            capped = d0 <= t < d0 + timedelta(seconds=CAPPED_S[trip["k"]])
            limit.append(5.0 if capped else 50.0)
        for name, values in (("lat", lat), ("lon", lon), ("alt_m", alt), ("charge_limit_kw", limit)):
            i = table.schema.get_field_index(name)
            table = table.set_column(i, table.schema.field(i), pc.cast(values, table.schema.field(i).type))
        pq.write_table(table, path)
    return trips


@pytest.fixture
def built(tmp_path: Path):
    trips = _scenario(tmp_path / "lake")
    wh = Warehouse(tmp_path)
    days = [date(2013, 6, 3) + timedelta(days=i) for i in range(3)]
    with wh.connect() as con:
        # First the first day alone: two trips, two visits per place, too few for a place altitude.
        build_trips_range(con, tmp_path / "lake", VEHICLE, days[:1], TZ)
        first = con.execute(
            "SELECT elevation_source, net_elevation_m FROM trips ORDER BY start_ts"
        ).fetchall()
        build_trips_range(con, tmp_path / "lake", VEHICLE, days, TZ)
        rows = con.execute("SELECT * FROM trips ORDER BY start_ts").df()
        again = con.execute("SELECT * FROM trips ORDER BY start_ts").df()
        build_trips_range(con, tmp_path / "lake", VEHICLE, days, TZ)  # a rerun replaces
        rerun = con.execute("SELECT * FROM trips ORDER BY start_ts").df()
    return trips, first, rows, again, rerun


def test_inputs_match_the_hand_computation(built):
    trips, first, rows, again, rerun = built
    assert len(rows) == 6
    assert first == [("track", pytest.approx(30.0)), ("track", pytest.approx(-30.0))]
    # A place's altitude: its true one plus the mean GPS error of its six visits (three trips start
    # there, three end there; each trip's error is the same at both of its ends).
    err = {p: sum(GPS_ERROR[t["k"]] for t in trips if p in (t["src"], t["dst"])) / 6 for p in PLACES}
    for t, r in zip(trips, rows.itertuples(), strict=True):
        want = (PLACES[t["dst"]][2] + err[t["dst"]]) - (PLACES[t["src"]][2] + err[t["src"]])
        assert r.elevation_source == "places"
        assert r.net_elevation_m == pytest.approx(want, abs=1e-9)
        assert r.start_alt_m == pytest.approx(PLACES[t["src"]][2] + GPS_ERROR[t["k"]], abs=1e-9)
        assert r.start_lat == pytest.approx(PLACES[t["src"]][0]) and r.end_lon == pytest.approx(
            PLACES[t["dst"]][1]
        )
        assert r.hilliness_m == pytest.approx(30.0)
        steps = 2 * STAND_S + DRIVE_S - 1  # the first row carries no step
        assert r.regen_cap_share == pytest.approx(CAPPED_S[t["k"]] / steps)
        assert r.regen_cap_source == "charge_limit"
        assert r.regen_cap == pytest.approx(r.kinetic * CAPPED_S[t["k"]] / steps)
        hours = steps / 3600
        assert r.duration_h == pytest.approx(hours)
        assert r.heating == pytest.approx((20 - 5.0) * 1.0 * hours) and r.cooling == 0
        if t["k"] == 0:
            assert math.isnan(r.park_h)
            park = 12.0  # unknown: counted as a night's park
        else:
            park = (t["start"] - trips[t["k"] - 1]["end"]).total_seconds() / 3600
            assert r.park_h == pytest.approx(park)
        assert r.warmup_heat == pytest.approx(math.log1p(park)) and r.warmup_cool == 0
        assert r.warmup == pytest.approx(math.log1p(park) * 15.0)
        assert math.isnan(r.start_alt_baro_m)  # no format logs a barometric altitude
    cols = ["trip_id", "net_elevation_m", "park_h", "warmup_heat", "regen_cap"]
    assert rerun[cols].equals(again[cols])
