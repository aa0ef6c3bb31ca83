"""The telemetry stage over a real source: a stray unreadable file is named once and quarantines nothing."""

from __future__ import annotations

import logging
import shutil
from datetime import date, timedelta
from pathlib import Path

import pytest

from pipelines.ingest.stage import ingest_vehicle_days
from pipelines.quality import quarantine


def test_stray_file_is_reported_once_and_quarantines_no_day(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, tum_dir: Path
) -> None:
    folder = tmp_path / "landing" / "tum01"
    folder.mkdir(parents=True)
    for name in ("TripA01.csv.gz", "TripA03.csv.gz", "overview.csv"):
        shutil.copy(tum_dir / name, folder / name)
    (folder / "notes.bin").write_bytes(b"\x00\x01not a log")
    (folder / "vehicle.toml").write_text('format = "tum_i3"\ntimezone = "Europe/Berlin"\n')
    days = [date(2019, 6, 25) + timedelta(days=i) for i in range(5)]  # trips on the 25th and the 28th

    logger = logging.getLogger("test_telemetry_stage")
    with caplog.at_level(logging.WARNING, logger=logger.name):
        result = ingest_vehicle_days(tmp_path / "landing", tmp_path / "home", {"tum01": days}, "run", logger)

    assert result.with_data == 2 and result.quarantined == {}
    assert quarantine.load(tmp_path / "home" / "lake").num_rows == 0
    stray = [r for r in caplog.records if "notes.bin" in r.getMessage()]
    assert len(stray) == 1 and stray[0].levelno == logging.ERROR


def test_a_pool_of_workers_builds_the_same_lake_as_one_process(
    tmp_path: Path, sim_week: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from concurrent.futures import ProcessPoolExecutor

    import polars as pl

    from pipelines import workers
    from pipelines.ingest import stage
    from pipelines.quality import gx

    submitted: list[date] = []
    judged_elsewhere: list[bool] = []

    def submit(fn, *args, what=""):  # type: ignore[no-untyped-def]
        judged_elsewhere.append(gx._validator is not None)
        return gx.submit(fn, *args, what=what)

    class CountingPool(ProcessPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):  # type: ignore[no-untyped-def]
            assert fn is workers.run_released  # the build, then the worker's freed memory given back
            submitted.append(args[3])  # (build_and_stage, vehicle_dir, config, day, ...)
            return super().submit(fn, *args, **kwargs)

    pools: dict = {}
    monkeypatch.setattr(workers, "ProcessPoolExecutor", CountingPool)
    monkeypatch.setattr(workers, "_POOLS", pools)
    monkeypatch.setattr(stage, "submit", submit)
    landing, _ = sim_week
    days = [date(2013, 1, 6) + timedelta(days=i) for i in range(8)]  # the week and the day before
    log = logging.getLogger("test_pool")
    one = ingest_vehicle_days(landing, tmp_path / "one", {"leaf01": days}, "r1", log, batch_days=3, workers=1)
    assert submitted == [] and judged_elsewhere == []  # built and judged here
    two = ingest_vehicle_days(landing, tmp_path / "two", {"leaf01": days}, "r2", log, batch_days=3, workers=2)
    assert submitted == days  # every day was built by a worker, in order
    # then judged in the validation process of the stage, from the staged days
    assert judged_elsewhere == [True] * 3 and gx._validator is None  # its 3 batches
    assert not pools  # and the stage released its workers (idle, they would hold their memory)
    for pool in pools.values():
        pool.shutdown()
    assert one.with_data == two.with_data >= 6 and one.rows == two.rows > 0
    assert (one.quarantined, one.warnings, one.passed) == (two.quarantined, two.warnings, two.passed)
    files = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one" / "lake").rglob("*.parquet"))
    assert files and files == sorted(
        p.relative_to(tmp_path / "two") for p in (tmp_path / "two" / "lake").rglob("*.parquet")
    )
    for f in files:
        if "quarantine" not in str(f):
            assert pl.read_parquet(tmp_path / "one" / f).equals(pl.read_parquet(tmp_path / "two" / f)), f


def test_the_file_index_read_by_workers_equals_the_one_read_here(
    tmp_path: Path, sim_week: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipelines import workers
    from pipelines.ingest import discover, read_vehicle_config

    landing, _ = sim_week
    vd = landing / "leaf01"
    cfg = read_vehicle_config(vd)
    monkeypatch.setenv("EV_ENERGY_INGEST_WORKERS", "1")
    here = discover.build_index(vd, cfg, tmp_path / "one.json")
    monkeypatch.setenv("EV_ENERGY_INGEST_WORKERS", "2")
    monkeypatch.setattr(discover, "POOL_MIN_FILES", 2)
    asked: list[int] = []

    def pool_of(n: int):  # type: ignore[no-untyped-def]
        asked.append(n)
        return workers.shared_pool(n)

    monkeypatch.setattr(discover, "shared_pool", pool_of)
    pooled = discover.build_index(vd, cfg, tmp_path / "two.json")
    assert asked == [2]  # the files were read by the pool's workers
    assert len(here) >= 10 and pooled == here
    assert (tmp_path / "one.json").read_text() == (tmp_path / "two.json").read_text()
    assert all(e.start_us is not None for e in here if e.format == "candump")
