"""The fast path on a log it was not written against (``bench/leafgen_mixed.py``): three interfaces,
11- and 29-bit ids, payloads of 0 to 8 bytes, other bus rates and jitter, full rate and 1 Hz, CAN FD
lines. Values are checked against the generator's truth, and the fast path against the simple one."""

from __future__ import annotations

from datetime import UTC, date, datetime
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from polars.testing import assert_frame_equal

from bench.leafgen_mixed import Truth, write_log
from pipelines.ingest import build_telemetry_day, read_vehicle_config
from pipelines.ingest.formats.candump import ReadStats, parse_chunk

DAY = date(2013, 6, 4)
T0 = datetime(2013, 6, 4, 7, 0, tzinfo=UTC).timestamp()


def _log(tmp_path: Path, minutes: float, **kw) -> tuple[Path, Truth]:
    vd = tmp_path / "mixed01"
    vd.mkdir()
    truth = write_log(vd / "mixed01_2013-06-04.log.gz", minutes / 60, T0, block_s=60, **kw)
    return vd, truth


def _per_second(truth: Truth, name: str, how: str) -> pl.DataFrame:
    ts, v = truth.signal(name)
    df = pl.DataFrame({"ts": ts, "sec": ts // 1_000_000, name: v}).sort("ts")
    agg = pl.col(name).mean() if how == "mean" else pl.col(name).last()
    return df.group_by("sec", maintain_order=True).agg(agg)


def _table(vd: Path, engine: str = "stream") -> tuple[pl.DataFrame, object]:
    built = build_telemetry_day(vd, read_vehicle_config(vd), DAY, engine=engine)
    df = pl.from_arrow(built.table).with_columns(sec=pl.col("ts").dt.epoch("s"))
    return df, built


def _check_truth(df: pl.DataFrame, truth: Truth) -> None:
    cur, volt = truth.signal("current"), truth.signal("voltage")
    power = pl.DataFrame({"sec": cur[0] // 1_000_000, "p": cur[1] * volt[1] / 1000}).group_by("sec").mean()
    want = (
        _per_second(truth, "current", "mean")
        .join(_per_second(truth, "voltage", "mean"), on="sec")
        .join(_per_second(truth, "speed", "mean"), on="sec", how="left")
        .join(power, on="sec")
    )
    got = df.join(want, on="sec", how="inner")
    assert got.height == df.height == want.height  # every second with a battery frame, no other
    np.testing.assert_allclose(got["battery_current_a"], got["current"], atol=1e-9)
    np.testing.assert_allclose(got["battery_voltage_v"], got["voltage"], atol=1e-9)
    np.testing.assert_allclose(got["battery_power_kw"], got["p"], rtol=1e-9)
    np.testing.assert_allclose(got["speed_can_kmh"], got["speed"], atol=1e-9)
    soc = _per_second(truth, "soc", "last").join(df, on="sec")
    np.testing.assert_allclose(soc["soc_pct"], soc["soc"], atol=1e-9)
    assert (df["discharge_limit_kw"] == 100.0).all() and (df["ambient_c"] == 15.0).all()


@pytest.mark.parametrize("full_rate", [True, False], ids=["full_rate", "one_hz"])
def test_values_match_the_generators_truth(tmp_path: Path, full_rate: bool) -> None:
    vd, truth = _log(tmp_path, 4 if full_rate else 30, full_rate=full_rate)
    df, built = _table(vd)
    assert built.report["frames_read"] == truth.frames  # every interface, both id widths
    assert built.issues == []
    _check_truth(df, truth)
    simple, _ = _table(vd, engine="simple")
    assert_frame_equal(df, simple, check_exact=False, rel_tol=1e-12, abs_tol=1e-12)


def test_can_fd_lines_are_refused_with_file_and_line(tmp_path: Path) -> None:
    vd, truth = _log(tmp_path, 2, fd_every=997)
    df, built = _table(vd)
    fd = [i for i in built.issues if "CAN FD" in i.message]
    assert len(fd) == 1 and fd[0].file == "mixed01_2013-06-04.log.gz" and fd[0].severity == "warning"
    assert fd[0].line == truth.fd_lines[0]
    shown = ", ".join(str(x) for x in truth.fd_lines[:5])
    assert f"{len(truth.fd_lines)} CAN FD line(s) refused (lines {shown}, ...)" in fd[0].message
    assert built.report["frames_read"] == truth.frames
    _check_truth(df, truth)  # the classic frames around them are all read


def test_a_log_of_fd_lines_only_is_an_error(tmp_path: Path) -> None:
    vd = tmp_path / "fd01"
    vd.mkdir()
    lines = [f"({T0 + k / 100:.6f}) can1 1DB##1{'00' * 12}" for k in range(200)]
    (vd / "fd01_2013-06-04.log").write_text("\n".join(lines) + "\n")
    _, built = _table(vd)
    assert built.table.num_rows == 0
    fd = [i for i in built.issues if "CAN FD" in i.message]
    assert fd and fd[0].severity == "error" and fd[0].line == 1


def test_the_scan_equals_the_regex_on_mixed_lines(tmp_path: Path) -> None:
    path = tmp_path / "m.log"
    write_log(path, 1 / 60, T0, fd_every=301)
    text = path.read_bytes()
    text += b"(1370329200.5) can0 1DB#0011\r\n(1370329200.1234567) vcan12 18DAF110#01020304\n"
    text += b"  (1370329200.000001)  can0  1DB#00  \n(1370329200.000001) can0 1db#aabbccddeeff0011\n"
    text += b"(1370329200.000001) can0 1DB#R\n\ngarbage\n(1370329200.000001) can0 1DB#001\n"
    for wanted in (None, np.array([0x1DB, 0x284, 0x18DAF110], np.uint32)):
        s1, s2 = ReadStats(), ReadStats()
        a = parse_chunk(text, 1, s1, wanted, fast=True)
        b = parse_chunk(text, 1, s2, wanted, fast=False)
        for col in ("ts_us", "can_id", "dlc", "data", "line"):
            np.testing.assert_array_equal(getattr(a, col), getattr(b, col), err_msg=col)
        fields = ("lines", "frames", "corrupt", "skipped", "corrupt_lines", "id_counts", "fd", "fd_lines")
        assert [getattr(s1, f) for f in fields] == [getattr(s2, f) for f in fields]
        assert s1.fd > 0 and s1.corrupt == 2 and s1.skipped == 2
