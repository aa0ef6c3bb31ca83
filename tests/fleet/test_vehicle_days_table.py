"""The ``vehicle_days`` table on its own: a rewrite replaces rows, and the freshness check reads it."""

from __future__ import annotations

import os
import time
from datetime import date
from pathlib import Path

from assets.landing import vehicles_uploading
from assets.resources import build_resources
from pipelines.warehouse import Warehouse
from pipelines.warehouse.vehicle_days import VehicleDayRow, latest_vehicle_days, write_vehicle_days

D1, D2 = date(2014, 3, 1), date(2014, 3, 2)


def _row(vehicle_id: str, day: date, status: str, run_id: str, reason: str | None = None) -> VehicleDayRow:
    return VehicleDayRow(
        vehicle_id, day, "s00", status, reason, 100 if status == "ok" else 0, 1, "ab", run_id, "0"
    )


def test_a_rewrite_replaces_rows_and_the_freshness_check_names_vehicles_not_ok(tmp_path: Path) -> None:
    home, landing = tmp_path / "home", tmp_path / "landing"
    warehouse = Warehouse(home)
    write_vehicle_days(warehouse, [_row("car1", D1, "ok", "r1"), _row("car1", D2, "ok", "r1")])
    write_vehicle_days(warehouse, [_row("car2", D1, "ok", "r1")])
    # A second run over car1's second day: that row is replaced, the others stay.
    write_vehicle_days(warehouse, [_row("car1", D2, "quarantined", "r2", "crc_pass_rate 0.90 < 0.95")])
    write_vehicle_days(warehouse, [_row("car2", D2, "refused", "r2", "vehicle.toml: bad timezone")])
    warehouse.publish()
    latest = latest_vehicle_days(home / "warehouse.duckdb")
    assert latest["car1"] == {
        "last_ok_day": D1,
        "last_day": D2,
        "last_status": "quarantined",
        "last_reason": "crc_pass_rate 0.90 < 0.95",
    }
    assert latest["car2"]["last_status"] == "refused"

    for vehicle_id in ("car1", "car2", "car3"):
        upload = landing / vehicle_id / "x.log"
        upload.parent.mkdir(parents=True)
        upload.write_text("(1393632000.000000) can0 1DB#00\n")
        os.utime(upload, (time.time(), time.time()))
    resources = build_resources(landing, home)
    result = vehicles_uploading(landing=resources["landing"], home=resources["home"])
    assert result.passed  # every vehicle uploaded just now
    assert result.metadata["last_day_not_ok"].value == {
        "car1": "2014-03-02: quarantined (crc_pass_rate 0.90 < 0.95)",
        "car2": "2014-03-02: refused (vehicle.toml: bad timezone)",
    }
    table = result.metadata["uploads"].value
    assert "| car1 |" in table and "| 2014-03-01 | quarantined |" in table
    assert table.splitlines()[-1].endswith("| - | - |")  # car3: never ingested


def test_no_published_warehouse_means_no_state_yet(tmp_path: Path) -> None:
    assert latest_vehicle_days(tmp_path / "warehouse.duckdb") == {}
