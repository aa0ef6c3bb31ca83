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
