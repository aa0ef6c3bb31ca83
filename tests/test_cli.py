"""The command line answers bad input with a message naming what was wrong, and exit status 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipelines.cli import main


def test_run_names_a_missing_landing_zone(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--landing", str(tmp_path / "nowhere"), "--home", str(tmp_path / "home")]) == 2
    err = capsys.readouterr().err
    assert "landing zone" in err and "does not exist" in err


def test_run_refuses_a_file_as_home(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "landing" / "leaf01").mkdir(parents=True)
    (tmp_path / "home").write_text("not a folder")
    assert main(["run", "--landing", str(tmp_path / "landing"), "--home", str(tmp_path / "home")]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err


def test_run_names_a_vehicle_that_is_not_there(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "landing" / "leaf01").mkdir(parents=True)
    args = [
        "run",
        "--landing",
        str(tmp_path / "landing"),
        "--home",
        str(tmp_path / "home"),
        "--vehicle",
        "leaf09",
    ]
    assert main(args) == 2
    assert "leaf09" in capsys.readouterr().err


def test_simulate_refuses_truth_inside_the_landing_zone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["simulate", "--out", str(tmp_path), "--truth", str(tmp_path / "truth"), "--end", "2013-01-01"]
    assert main([*args, "--no-progress"]) == 2
    assert "must not be inside" in capsys.readouterr().err


def test_simulate_refuses_an_end_before_the_start(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["simulate", "--out", str(tmp_path / "l"), "--truth", str(tmp_path / "t"), "--start", "2014-01-02"]
    assert main([*args, "--end", "2014-01-01", "--no-progress"]) == 2
    assert "before --start" in capsys.readouterr().err
