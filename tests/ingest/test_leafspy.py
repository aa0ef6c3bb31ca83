"""Leaf Spy Pro CSV in every layout of leafspy-format.md, generated with a known truth."""

from __future__ import annotations

import json
from datetime import UTC, date, datetime
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipelines.ingest import build_telemetry_day, discover_days, read_vehicle_config, write_partition
from pipelines.ingest.formats.leafspy import EXTRA, HEADER_155

VIN = "SJNFAAZE0U6012345"
T0 = int(datetime(2014, 7, 1, 7, 30, tzinfo=UTC).timestamp())  # 09:30 Brussels (CEST)


def _degmin(x: float) -> str:
    deg = int(abs(x))
    s = f"{deg} {(abs(x) - deg) * 60:.5f}"
    return "-" + s if x < 0 else s


def _row(i: int, t: int, ncols: int, charging: bool = False) -> list[str]:
    names = HEADER_155 + EXTRA + ("extra160",)
    v = {n: "0" for n in names[:ncols]}
    speed = 0.0 if charging else 40 + 20 * np.sin(i / 10)
    amps = -12.0 if charging else 30 + speed * 0.5
    v.update(
        {
            "Date/Time": datetime.fromtimestamp(t, UTC).astimezone().strftime("%m/%d/%Y %H:%M:%S"),
            "Lat": _degmin(50.85 + i * 1e-4),
            "Long": _degmin(4.35),
            "Elv": "55",
            "Speed": f"{speed:.2f}",
            "Gids": "180",
            "SOC": "652086",
            "Pack Volts": "375.5",
            "Pack Amps": f"{amps:.2f}",
            "VIN": VIN,
            "Ambient": "59",  # °F = 15 °C
            "epoch time": str(t),
            "Est Pwr Htr(250w)": "2",
            "Plug State": "1" if charging else "0",
            "Pack T4 F": "none",
        }
    )
    return [v[n] for n in names[:ncols]]


def _truth(rows: list[tuple[int, float, float, float]]) -> tuple[float, float]:
    t = np.array([r[0] for r in rows], float)
    p = np.array([r[1] * r[2] for r in rows])
    s = np.array([r[3] for r in rows])
    return float(np.trapezoid(p, t) / 3.6e6), float(np.trapezoid(s, t) / 3600)


def test_all_layouts_headerless_switch_and_corrupt_line(tmp_path: Path) -> None:
    vd = tmp_path / "leafspy01"
    vd.mkdir()
    truth_rows = []
    lines_a = [",".join(HEADER_155)]
    t = T0
    i = 0
    for _ in range(40):  # 155 columns, some rows with a trailing comma
        r = _row(i, t, 155)
        lines_a.append(",".join(r) + ("," if i % 3 == 0 else ""))
        truth_rows.append((t, 375.5, float(r[9]), float(r[4])))
        t, i = t + 5, i + 1
    lines_a.append(",".join(["1"] * 400))  # corrupt line: far too many fields
    lines_a.append(",".join((*HEADER_155, *EXTRA)))  # layout switch to 159 part-way
    for _ in range(40):
        r = _row(i, t, 159)
        lines_a.append(",".join(r))
        truth_rows.append((t, 375.5, float(r[9]), float(r[4])))
        t, i = t + 5, i + 1
    (vd / "Log_U6012345_140701_3A7C.csv").write_text("\n".join(lines_a) + "\n")
    lines_b = []  # continuation file: no header, 155-column layout
    for _ in range(40):
        r = _row(i, t, 155)
        lines_b.append(",".join(r))
        truth_rows.append((t, 375.5, float(r[9]), float(r[4])))
        t, i = t + 5, i + 1
    (vd / "Log_U6012345_140701_3A7C_2.csv").write_text("\r\n".join(lines_b) + "\r\n")
    lines_c = [",".join((*HEADER_155, *EXTRA[:3]))]  # 158 and 160 layouts in a third file
    for _ in range(20):
        r = _row(i, t, 158)
        lines_c.append(",".join(r))
        truth_rows.append((t, 375.5, float(r[9]), float(r[4])))
        t, i = t + 5, i + 1
    lines_c.append(",".join((*HEADER_155, *EXTRA, "extra160")))
    for _ in range(20):
        r = _row(i, t, 160)
        lines_c.append(",".join(r))
        truth_rows.append((t, 375.5, float(r[9]), float(r[4])))
        t, i = t + 5, i + 1
    t += 600  # parked, then charging rows
    for _ in range(12):
        lines_c.append(",".join(_row(i, t, 160, charging=True)))
        t += 5
    (vd / "Log_U6012345_140701_3A7C_3.csv").write_text("\n".join(lines_c) + "\n")

    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == [date(2014, 7, 1)]
    r = build_telemetry_day(vd, cfg, date(2014, 7, 1))
    corrupt = [x for x in r.issues if "wrong number of fields" in x.message]
    assert len(corrupt) == 1 and corrupt[0].line == 42 and corrupt[0].file.endswith("3A7C.csv")
    df = pl.from_arrow(r.table)
    drive = df.filter(~pl.col("charging"))
    assert df.height == 160 + 12 and drive.height == 160
    assert df.filter(pl.col("charging")).height == 12  # plugged, current into the pack, standing
    e_true, d_true = _truth(truth_rows)
    assert drive["step_energy_kwh"].sum() == pytest.approx(e_true, rel=0.005)
    assert drive["step_distance_km"].sum() == pytest.approx(d_true, rel=0.01)
    assert df["soc_pct"][0] == pytest.approx(65.2086)
    assert df["ambient_c"][0] == pytest.approx(15.0)
    assert df["lat"][0] == pytest.approx(50.85) and df["heater_power_w"][0] == 500
    # 5 s cadence: steps of 5 s are not lapses, the 600 s parking gap is
    assert df["is_lapse"].sum() == 1 and r.report["nominal_cadence_s"] == 5.0
    assert set(df["speed_source"].unique()) == {"can"}
    # the telemetry carries no VIN, not even the part in the file names
    path = write_partition(tmp_path / "lake", "leafspy01", date(2014, 7, 1), r.table, r.report)
    assert b"U6012345" not in path.read_bytes() and VIN.encode() not in path.read_bytes()
    assert "U6012345" not in str(pq.read_schema(path).metadata)


def test_a_realistic_owner_corpus_keeps_its_rows_and_days(tmp_path: Path) -> None:
    """leafgen's owner corpus: reversing, a 95 degC sentinel, 155 -> 158 fields mid-file, both date orders
    (European files without the epoch), 5-20 s gaps: every line read, no day lost, >= 98 % of the distance."""
    from pipelines.ingest.stage import ingest_vehicle_days
    from pipelines.warehouse import Warehouse, build_trips_range

    from .leafgen import leafspy_corpus

    landing = tmp_path / "landing"
    truth = leafspy_corpus(landing / "leaf2013", days=8)
    cfg = read_vehicle_config(landing / "leaf2013")
    days = discover_days(landing / "leaf2013", cfg)
    assert days == truth["days"]  # European dates are not read as other days
    log = type("L", (), {"error": print, "warning": print, "info": print})()
    result = ingest_vehicle_days(landing, tmp_path / "home", {"leaf2013": days}, None, log)
    assert result.quarantined == {} and result.contract_held
    assert not [w for w in result.warnings if "skipped" in w]
    assert any("158 fields under a header of 155" in w for w in result.warnings)
    tel = pl.concat(
        [
            pl.read_parquet(p)
            for p in sorted((tmp_path / "home" / "lake" / "telemetry_1hz").rglob("*.parquet"))
        ]
    )
    assert tel.height == truth["data_lines"]
    assert (tel["speed_kmh"] < 0).sum() > 0  # reversing kept, signed
    assert tel["ambient_c"].null_count() >= 1 and tel["ambient_c"].max() < 60
    assert tel["step_distance_km"].sum() >= 0.98 * truth["distance_km"]
    # ... and reaches the trips: reversing is moving, the gaps are bridged, no second is cut off.
    with Warehouse(tmp_path / "home").connect() as con:
        build_trips_range(con, tmp_path / "home" / "lake", "leaf2013", days, cfg.timezone)
        (trip_km,) = con.execute("SELECT sum(distance_km) FROM trips").fetchone()
    assert trip_km >= 0.98 * truth["distance_km"]
    lake_reports = (tmp_path / "home" / "lake" / "ingest_reports").rglob("reports.json")
    reports = [r for p in lake_reports for r in json.loads(p.read_text()).values()]
    assert len(reports) == len(days) and all(r["profile"] == "leaf_aze0_24" for r in reports)


def test_a_clock_jump_row_is_dropped_and_named_not_a_day(tmp_path: Path) -> None:
    vd = tmp_path / "leafspy02"
    vd.mkdir()
    lines = [",".join(HEADER_155)]
    for i in range(60):
        lines.append(",".join(_row(i, T0 + 5 * i, 155)))
    jump = int(datetime(2022, 5, 1, 12, tzinfo=UTC).timestamp())
    lines.insert(30, ",".join(_row(99, jump, 155)))  # line 31: the phone's clock in 2022
    (vd / "Log_U6012345_140701_3A7D.csv").write_text("\n".join(lines) + "\n")
    cfg = read_vehicle_config(vd)
    assert discover_days(vd, cfg) == [date(2014, 7, 1)]
    r = build_telemetry_day(vd, cfg, date(2014, 7, 1))
    [far] = [i for i in r.issues if "far outside the file's own time span" in i.message]
    assert far.line == 31 and "<vin>" in far.file and r.report["frames_dropped"]["outside_span"] == 1
    assert r.table.num_rows == 60
