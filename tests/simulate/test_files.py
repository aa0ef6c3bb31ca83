"""The landing zone: names, layouts, CAN decoding with the project's DBC, NMEA checksums, determinism."""

from __future__ import annotations

import gzip
import hashlib
from datetime import date, datetime, time
from pathlib import Path
from zoneinfo import ZoneInfo

import cantools
import numpy as np
import polars as pl
import pytest

from pipelines.can.crc import crc8
from pipelines.can.decode import LEAF_DBC
from pipelines.simulate import FaultConfig, simulate

from .helpers import nmea_ok, read_candump, rmc_second

TZ = ZoneInfo("Europe/Brussels")
CRC_IDS = {0x1DB, 0x1DC, 0x55B}


def _db():
    # The project's own DBC (shipped in the package): missing, the test fails rather than skips.
    return cantools.database.load_file(str(LEAF_DBC))


def test_layout_and_vehicle_toml(clean_sim) -> None:
    landing, truth, summary = clean_sim
    vdir = landing / "leaf01"
    toml = (vdir / "vehicle.toml").read_text()
    for key in (
        'format = "candump"',
        'timezone = "Europe/Brussels"',
        'model = "nissan_leaf_2012"',
        "mass_kg = 1700.0",
    ):
        assert key in toml
    logs = sorted(vdir.glob("leaf01_????-??-??.log.gz"))
    assert logs and all(p.with_name(p.name.replace(".log.gz", ".nmea")).exists() for p in logs)
    assert summary.days_written == len(logs) and summary.files == 2 * len(logs) + 1
    assert not any(truth.resolve() in p.resolve().parents for p in landing.rglob("*"))
    raw = logs[0].read_bytes()
    assert raw[:2] == b"\x1f\x8b" and raw[4:8] == b"\0\0\0\0"  # gzip with mtime 0


def test_files_split_at_local_midnight(clean_sim) -> None:
    for log in sorted((clean_sim[0] / "leaf01").glob("*.log.gz")):
        d = date.fromisoformat(log.name[7:17])
        frames, _ = read_candump(log)
        ts = np.array([f[0] for f in frames])
        lo = datetime.combine(d, time(0), TZ).timestamp()
        hi = datetime.combine(date.fromordinal(d.toordinal() + 1), time(0), TZ).timestamp()
        assert ts.min() >= lo and ts.max() < hi


def test_every_frame_decodes_with_the_dbc_and_passes_crc(clean_sim) -> None:
    db = _db()
    n = 0
    for log in sorted((clean_sim[0] / "leaf01").glob("*.log.gz"))[:4]:
        frames, bad = read_candump(log)
        assert bad == []
        last_counter = None
        for _, cid, data in frames:
            msg = db.decode_message(cid, data, decode_choices=False)
            if cid in CRC_IDS:
                assert crc8(data[:7]) == data[7] == msg["CRC"]
            if cid == 0x1DB:
                assert msg["RollingCounter"] != last_counter
                last_counter = msg["RollingCounter"]
                assert 250 <= msg["BatteryVoltage"] <= 400
            if cid == 0x55B:
                assert 0 <= msg["SOC"] <= 100
            n += 1
    assert n > 10_000


def test_faulty_frames_are_exactly_the_injected_ones(faulty_sim) -> None:
    landing, truth, _ = faulty_sim
    db = _db()
    faults = pl.read_parquet(truth / "faults.parquet")
    for log in sorted((landing / "leaf01").glob("*.log.gz")):
        f = faults.filter(pl.col("file") == log.name)
        if log.stat().st_size == 0:
            assert "empty_file" in set(f["kind"])
            continue
        frames, bad = read_candump(log)
        n_trunc = f.filter(pl.col("kind") == "truncated_last_line").height
        assert len(bad) == f.filter(pl.col("kind") == "corrupt_line").height + n_trunc
        bad_crc = 0
        for _, cid, data in frames:
            db.decode_message(cid, data, decode_choices=False)  # decodes even when corrupt
            if cid in CRC_IDS and crc8(data[:7]) != data[7]:
                bad_crc += 1
        # a corrupt line can hit a bad-CRC frame, so allow that many fewer
        n_corrupt = f.filter(pl.col("kind") == "corrupt_line").height
        n_bad = f.filter(pl.col("kind") == "bad_crc").height
        assert n_bad - n_corrupt - n_trunc <= bad_crc <= n_bad


def _void_and_logged_seconds(nm: Path) -> tuple[set[int], set[int]]:
    """UTC seconds whose (checksum-valid) RMC sentence reports a void fix, and all seconds with one."""
    void, logged = set(), set()
    for x in nm.read_bytes().split(b"\n"):
        sec = rmc_second(x) if nmea_ok(x) else None
        if sec is not None:
            logged.add(sec)
            if x.split(b",")[2] == b"V":
                void.add(sec)
    return void, logged


def test_nmea_sentences_check_unless_injected(clean_sim, faulty_sim) -> None:
    for nm in sorted((clean_sim[0] / "leaf01").glob("*.nmea")):
        lines = nm.read_bytes().split(b"\n")
        assert lines[-1] == b""
        assert all(nmea_ok(x) for x in lines[:-1])
        assert {x[:6] for x in lines[:-1]} == {b"$GPRMC", b"$GPGGA"}
        assert _void_and_logged_seconds(nm)[0] == set()  # no GPS loss injected: every fix valid
    landing, truth, _ = faulty_sim
    faults = pl.read_parquet(truth / "faults.parquet")
    lost: set[int] = set()  # seconds inside an injected GPS loss
    for a, b in faults.filter(pl.col("kind") == "gps_loss").select("start_ts", "end_ts").iter_rows():
        lost.update(range(int(a.timestamp()), int(b.timestamp())))
    n_void = 0
    for nm in sorted((landing / "leaf01").glob("*.nmea")):
        f = faults.filter(pl.col("file") == nm.name)
        lines = [x for x in nm.read_bytes().split(b"\n") if x]
        failing = sum(not nmea_ok(x) for x in lines)
        expected = f.filter(pl.col("kind").is_in(["nmea_bad_checksum", "truncated_last_line"])).height
        assert failing == expected
        # a void fix (RMC status V) is written exactly in the logged seconds of an injected loss
        void, logged = _void_and_logged_seconds(nm)
        assert void == logged & lost, nm.name
        n_void += len(void)
    assert n_void > 0  # the faulty weeks do lose the GPS (gps_loss_prob = 0.5)


def test_gps_error_is_realistic(clean_sim) -> None:
    """Horizontal error of a few metres, correlated second to second; vertical several times larger."""
    nm = sorted((clean_sim[0] / "leaf01").glob("*.nmea"))[0]
    lats, alts = [], []
    for x in nm.read_bytes().split(b"\n"):
        p = x.split(b",")
        if x.startswith(b"$GPGGA") and p[6] == b"1":
            lats.append(int(p[2][:2]) + float(p[2][2:]) / 60)
            alts.append(float(p[9]))
    lat = np.array(lats)
    step_m = np.abs(np.diff(lat)) * 111_320
    assert np.median(step_m) < 30  # positions move smoothly, not by independent metres-scale jumps
    assert np.min(alts) > -50 and np.max(alts) < 200


def test_same_seed_gives_identical_files(tmp_path: Path) -> None:
    def digest(root: Path) -> dict[str, str]:
        return {
            str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file()
        }

    kw = {"start": date(2013, 6, 3), "end": date(2013, 6, 4), "seed": 5, "progress": False}
    simulate(tmp_path / "a" / "land", tmp_path / "a" / "truth", **kw)
    simulate(tmp_path / "b" / "land", tmp_path / "b" / "truth", **kw)
    simulate(tmp_path / "c" / "land", tmp_path / "c" / "truth", **{**kw, "seed": 6})
    a, b = digest(tmp_path / "a" / "land"), digest(tmp_path / "b" / "land")
    assert a == b and len(a) >= 3
    assert a != digest(tmp_path / "c" / "land")
    for name in ("trips.parquet", "faults.parquet"):
        assert pl.read_parquet(tmp_path / "a" / "truth" / name).equals(
            pl.read_parquet(tmp_path / "b" / "truth" / name)
        )


def test_truth_inside_landing_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="inside the landing zone"):
        simulate(
            tmp_path / "land",
            tmp_path / "land" / "truth",
            start=date(2013, 1, 1),
            end=date(2013, 1, 1),
            progress=False,
        )


def test_full_rate_frames_at_bus_rates(tmp_path: Path) -> None:
    s = simulate(
        tmp_path / "land",
        tmp_path / "truth",
        start=date(2013, 5, 6),
        end=date(2013, 5, 7),
        seed=2,
        rate="full",
        faults=FaultConfig.none(),
        progress=False,
    )
    log = sorted((tmp_path / "land" / "leaf01").glob("*.log.gz"))[0]
    text = gzip.decompress(log.read_bytes())
    ids = np.frombuffer(text, dtype=np.uint8).reshape(-1, 46)[:, 25:28].copy().view("S3").ravel()
    seconds = np.unique(
        np.frombuffer(text, dtype=np.uint8).reshape(-1, 46)[:, 1:11].copy().view("S10").ravel()
    ).size
    counts = {k.decode(): int(v) for k, v in zip(*np.unique(ids, return_counts=True), strict=True)}
    expected = {"1DB": 100, "1DC": 100, "284": 50, "55B": 10, "54C": 10, "54F": 10, "5BC": 2}
    for cid, hz in expected.items():
        assert counts[cid] == hz * seconds
    assert s.frames >= len(ids)


def test_fleet_mode_spreads_parameters(tmp_path: Path) -> None:
    s = simulate(
        tmp_path / "land",
        tmp_path / "truth",
        vehicles=3,
        start=date(2013, 9, 2),
        end=date(2013, 9, 3),
        seed=4,
        progress=False,
    )
    v = pl.read_parquet(tmp_path / "truth" / "vehicles.parquet")
    assert v["vehicle_id"].to_list() == ["leaf01", "leaf02", "leaf03"] and s.vehicles == 3
    assert v["mass_kg"].n_unique() == 3 and v["cd_a_m2"].n_unique() == 3
    assert v.row(0, named=True)["mass_kg"] == 1700.0
    assert {p.name for p in (tmp_path / "land").iterdir()} == {"leaf01", "leaf02", "leaf03"}
