"""The GX runner: per-partition verdicts from one pass, and suites that cannot silently weaken."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd
import pytest

from pipelines import settings
from pipelines.quality import gx
from pipelines.quality.gx import validate_frame

SUITES = sorted(p.stem for p in (Path(__file__).resolve().parents[1] / "expectations").glob("*.json"))


@pytest.mark.parametrize("suite", SUITES)
def test_every_suite_uses_only_known_expectations(suite: str) -> None:
    gx._suite(suite)  # raises on an unknown expectation type


def test_unknown_expectation_type_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bad = {
        "name": "bad",
        "expectations": [{"type": "expect_column_pair_values_A_to_be_greater_than_B", "kwargs": {}}],
    }
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    monkeypatch.setenv("EV_ENERGY_EXPECTATIONS", str(tmp_path))
    gx.load_suite.cache_clear()
    with pytest.raises(ValueError, match="unknown expectation type"):
        gx._suite("bad")
    gx.load_suite.cache_clear()


def test_one_pass_judges_each_partition_with_its_own_mostly() -> None:
    # 60 % of day B's seconds are flagged: B fails the 50 % "mostly", though over A+B it is 30 %.
    good = pd.DataFrame({"partition": "A", "quality_ok": [True] * 1000})
    bad = pd.DataFrame({"partition": "B", "quality_ok": [True] * 400 + [False] * 600})
    frame = pd.concat([good, bad], ignore_index=True)
    frame["vehicle_id"] = "leaf01"
    frame["ts"] = pd.date_range("2013-01-01", periods=len(frame), freq="s", tz="UTC")
    outcome = validate_frame(frame, "telemetry_1hz", partition_column="partition")
    failed = {f.column for f in outcome.partition_failures.get("B", [])}
    assert "quality_ok" in failed
    assert "quality_ok" not in {f.column for f in outcome.partition_failures.get("A", [])}


def test_not_null_mostly_counts_every_row() -> None:
    # 40 % of day B has no speed: it passes "speed on 1 % of the seconds"; day C has none at all.
    frame = pd.DataFrame(
        {
            "partition": ["B"] * 100 + ["C"] * 100,
            "speed_kmh": [50.0] * 60 + [None] * 40 + [None] * 100,
        }
    )
    frame["vehicle_id"] = "leaf01"
    frame["ts"] = pd.date_range("2013-01-01", periods=len(frame), freq="s", tz="UTC")
    outcome = validate_frame(frame, "telemetry_1hz", partition_column="partition")
    assert "speed_kmh" not in {f.column for f in outcome.partition_failures.get("B", [])}
    assert "speed_kmh" in {f.column for f in outcome.partition_failures.get("C", [])}


def _two_days() -> pd.DataFrame:
    good = pd.DataFrame({"partition": "A", "quality_ok": [True] * 1000})
    bad = pd.DataFrame({"partition": "B", "quality_ok": [True] * 400 + [False] * 600})
    frame = pd.concat([good, bad], ignore_index=True)
    frame["vehicle_id"] = "leaf01"
    frame["ts"] = pd.date_range("2013-01-01", periods=len(frame), freq="s", tz="UTC")
    return frame


def test_the_validation_process_gives_the_verdict_of_this_process_and_falls_back_if_it_dies() -> None:
    frame = _two_days()
    here = validate_frame(frame, "telemetry_1hz", partition_column="partition")
    with gx.validation_process():
        pool = gx._validator
        assert pool is not None
        there = validate_frame(frame, "telemetry_1hz", partition_column="partition")
        [worker] = pool._processes.values()  # the one process that imported GX and ran the suite
        assert worker.pid != os.getpid() and worker.is_alive()
        assert there == here and "quality_ok" in {f.column for f in there.partition_failures["B"]}
        pending = gx.submit_validation(frame, "telemetry_1hz", partition_column="partition")
        assert pending() == here  # started there, collected when asked for
        worker.kill()
        worker.join()
        assert validate_frame(frame, "telemetry_1hz", partition_column="partition") == here
        assert gx._validator is None  # the dead process is dropped, this process validates
    assert gx._validator is None
    assert gx.submit_validation(frame, "telemetry_1hz", partition_column="partition")() == here


def test_gx_process_days_is_a_whole_number(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("EV_ENERGY_GX_PROCESS_DAYS", "3")
    assert settings.gx_process_days() == 3
    monkeypatch.setenv("EV_ENERGY_GX_PROCESS_DAYS", "a week")
    with pytest.raises(ValueError, match="EV_ENERGY_GX_PROCESS_DAYS"):
        settings.gx_process_days()
