"""One good vehicle and a dozen hostile ones: the good one's data arrives once, each bad case is named,
the raw files are unchanged, and no day outside the real data's days is made."""

from __future__ import annotations

import gzip
import hashlib
import re
import shutil
from datetime import UTC, date, datetime
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pytest

from pipelines.ingest.lake import lake_vehicle_days, vehicle_rows
from pipelines.ingest.stage import ingest_vehicle_days
from pipelines.landing import days_with_data
from pipelines.layout import HomeLayout
from pipelines.simulate import simulate
from pipelines.simulate.faults import FaultConfig

from .leafgen import candump_lines, make_drive, write_text

START, END = date(2013, 3, 4), date(2013, 3, 5)
T_DAY = datetime(2013, 3, 6, 9, 0, tzinfo=UTC).timestamp()  # the hostile logs' one real day


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def error(self, text: str) -> None:
        self.lines.append(text)

    warning = info = error


def _candump(folder: Path, name: str, extra: list[str] | None = None, at: int | None = None) -> None:
    lines = candump_lines(make_drive(T_DAY, n=120))
    if extra:
        pos = len(lines) // 2 if at is None else at
        lines[pos:pos] = extra
    write_text(folder / name, lines, gz=name.endswith(".gz"))


def _hash_tree(root: Path) -> dict[str, str]:
    return {
        p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def landing(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    root = tmp_path_factory.mktemp("hostile")
    land = root / "landing"
    simulate(land, root / "truth", start=START, end=END, seed=3, faults=FaultConfig.none(), progress=False)
    good = next(p for p in land.iterdir())
    good_log = sorted(good.glob("*.log.gz"))[0]
    rng = np.random.default_rng(0)

    def folder(name: str, toml: str | None = 'format = "candump"\nmodel = "nissan_leaf_2012"\n') -> Path:
        (land / name).mkdir()
        if toml is not None:
            (land / name / "vehicle.toml").write_text(toml)
        return land / name

    raw = good_log.read_bytes()
    (folder("trunc_gzip") / "day.log.gz").write_bytes(raw[: len(raw) // 2])
    (folder("random_bytes", None) / "blob.log").write_bytes(rng.bytes(200_000))
    (folder("nul_bytes", None) / "zeros.log").write_bytes(b"\0" * 100_000)
    (folder("empty_file", None) / "empty.log").write_bytes(b"")
    t_early = T_DAY - 3 * 86_400
    _candump(folder("early_2mb"), "day.log", [f"({t_early:.6f}) can0 1DB#" + "AB" * 1_000_000])
    _candump(
        folder("clock_jump"),
        "day.log",
        [f"({datetime(2022, 5, 1, tzinfo=UTC).timestamp():.6f}) can0 1DB#0000000000000000"],
    )
    other = [
        f"({T_DAY + i * 0.01:.6f}) can0 {0x3A0 + i % 7:03X}#{rng.bytes(8).hex().upper()}" for i in range(5000)
    ]
    write_text(folder("other_bus") / "bus.log", other)
    folder("bad_toml", "format = [unclosed\n")
    shutil.copy(good_log, folder("bad name!") / good_log.name)
    shutil.copy(good_log, folder("ünïcode") / good_log.name)
    # data from before the first daily partition (2010-12-01): refused per day, not for the landing
    old = datetime(2009, 6, 1, 9, 0, tzinfo=UTC).timestamp()
    write_text(folder("too_early") / "old.log", candump_lines(make_drive(old, n=60)))
    _candump(land / "too_early", "new.log")
    with gzip.open(land / "gz_text_plain.log.gz", "wb") as f:  # a stray file at the root: no vehicle
        f.write(b"not a vehicle")
    return land, good.name


def test_hostile_landing(landing: tuple[Path, str], tmp_path: Path) -> None:
    landing, good = landing
    before = _hash_tree(landing)
    home = tmp_path / "home"
    found = days_with_data(landing, home)
    refused = {r.vehicle_id: r for r in found.refused}
    # each bad folder name or config is named, with its reason, and did not stop the others
    assert {"bad name!", "ünïcode", "bad_toml"} <= set(refused)
    assert "vehicle id" in refused["bad name!"].reason and "TOML" in refused["bad_toml"].reason
    assert (
        refused["too_early"].day == date(2009, 6, 1)
        and "first daily partition" in refused["too_early"].reason
    )
    # no day outside the real data's days: an early timestamp on a 2 MB line, a clock jump of years
    real = date(2013, 3, 6)
    assert found["early_2mb"] == [real] and found["clock_jump"] == [real] and found["too_early"] == [real]
    assert found[good] == [START, END]
    for v in ("trunc_gzip", "random_bytes", "nul_bytes", "empty_file", "other_bus"):
        assert all(d.year == 2013 for d in found.get(v, [])), v

    log = _Log()
    result = ingest_vehicle_days(landing, home, dict(found), run_id="t", log=log)
    named = " ".join([*log.lines, *result.quarantined, *result.warnings, *map(str, found.refused)])
    for v in (
        "trunc_gzip",
        "random_bytes",
        "nul_bytes",
        "empty_file",
        "other_bus",
        "early_2mb",
        "clock_jump",
    ):
        assert v in named, v
    jump = next(w for w in result.warnings if w.startswith("clock_jump"))
    assert "far outside the file's own time span" in jump and "day.log:" in jump  # file and line
    assert "clock jumps back" not in " ".join(result.warnings)  # the real frames after it are kept
    # the good vehicle's data present once, every day passing
    lake = HomeLayout(home).lake
    days = lake_vehicle_days(lake.root)[good]
    tel = pl.concat([pl.from_arrow(vehicle_rows(lake.partition(good, d), good)) for d in days])
    assert len(days) == 2 and tel["ts"].is_unique().all()
    assert not [k for k in result.quarantined if k.startswith(good + "|")]
    assert result.contract_held
    # raw files unchanged
    assert _hash_tree(landing) == before


def test_hostile_landing_runs_to_the_end(
    landing: tuple[Path, str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`ev-energy run` over the same landing: exit 0, the good vehicle's trips once, every bad case named
    in the summary or the run log, raw files unchanged, no lake day outside the real data's days."""
    from pipelines.cli import main

    landing, good = landing
    before = _hash_tree(landing)
    home = tmp_path / "home"
    assert main(["run", "--landing", str(landing), "--home", str(home)]) == 0
    out = capsys.readouterr().out
    log = next((home / "logs").glob("run-*.log")).read_text(encoding="utf-8")
    assert "succeeded" in out and "inputs refused" in out
    # Every input the landing index refuses is counted in the summary: ingest reads no file it refused.
    refused_by_index = days_with_data(landing, tmp_path / "index_only").refused
    shown = int(re.search(r"inputs refused:\s+(\d+)", out)[1])
    assert shown >= len(refused_by_index) > 0
    for v in ("bad name!", "ünïcode", "bad_toml", "too_early"):  # refused before the run
        assert v in log, v
    for v in ("trunc_gzip", "random_bytes", "nul_bytes", "early_2mb", "clock_jump"):
        assert v in log, v
    con = duckdb.connect(str(home / "warehouse.duckdb"), read_only=True)
    try:
        trips = pl.from_arrow(con.sql("SELECT vehicle_id, trip_id, date FROM trips").to_arrow_table())
    finally:
        con.close()
    ours = trips.filter(pl.col("vehicle_id") == good)
    assert len(ours) > 0 and ours["trip_id"].is_unique().all()
    assert set(ours["date"].to_list()) <= {START, END}
    days = {d for ds in lake_vehicle_days(HomeLayout(home).lake.root).values() for d in ds}
    assert days <= {START, END, date(2013, 3, 6)}
    assert _hash_tree(landing) == before


def test_hostile_landing_judged_by_the_validation_process_as_here(
    landing: tuple[Path, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Built by two workers, a stage judges its days in a validation process of its own from the days
    # the workers staged; the verdicts, the quarantine and the lake are those of a stage built here.
    from pipelines.ingest import stage
    from pipelines.quality import quarantine

    landing, _ = landing
    found = dict(days_with_data(landing, tmp_path / "index"))
    monkeypatch.setattr(stage, "POOL_MIN_DAYS", 2)  # its 7 days through the pool
    here = ingest_vehicle_days(landing, tmp_path / "one", found, run_id="t", log=_Log(), workers=1)
    pooled = ingest_vehicle_days(landing, tmp_path / "two", found, run_id="t", log=_Log(), workers=2)
    assert here.quarantined and pooled.quarantined == here.quarantined
    assert (pooled.passed, pooled.flagged, pooled.built) == (here.passed, here.flagged, here.built)
    assert pooled.failures_markdown() == here.failures_markdown() and pooled.suite_errors == here.suite_errors
    lakes = [HomeLayout(tmp_path / h).lake.root for h in ("one", "two")]
    verdicts = [quarantine.load(lake).drop_columns(["recorded_at"]) for lake in lakes]  # when, not what
    assert verdicts[0].num_rows and verdicts[1].equals(verdicts[0])
    files = [sorted(p.relative_to(lake) for p in lake.glob("telemetry_1hz/**/*.parquet")) for lake in lakes]
    assert files[0] and files[1] == files[0]
    for f in files[0]:
        assert pl.read_parquet(lakes[0] / f).equals(pl.read_parquet(lakes[1] / f)), f
