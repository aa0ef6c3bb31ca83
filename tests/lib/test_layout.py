"""The landing zone's uploads of a vehicle folder (pipelines.layout.upload_files)."""

from __future__ import annotations

from pathlib import Path

from pipelines.layout import is_upload, upload_files


def _reference(vehicle_dir: Path) -> list[Path]:
    """What the listing was written as: pathlib's recursive glob, each path tested."""
    return [
        p
        for p in sorted(vehicle_dir.rglob("*"))
        if p.is_file() and is_upload(p.relative_to(vehicle_dir).as_posix())
    ]


def test_the_uploads_of_a_folder_as_the_recursive_glob_finds_them(tmp_path: Path) -> None:
    v = tmp_path / "leaf01"
    elsewhere = tmp_path / "elsewhere"
    files = [
        "leaf01_2013-01-02.log.gz",
        "leaf01_2013-01-02.nmea",
        "a-b.log",  # sorts after a/b.log as a path (by parts), before it as a string
        "a/b.log",
        "a/b/c.csv",
        "sub/2013/x.log",
        "sub/vehicle.toml",  # a vehicle.toml anywhere is configuration
        "vehicle.toml",
        "notes.md",
        ".hidden.log",
        ".sync/x.log",
        "sub/.cache/y.log",
    ]
    for name in files:
        (v / name).parent.mkdir(parents=True, exist_ok=True)
        (v / name).write_text("x")
    (elsewhere / "z.log").parent.mkdir(parents=True)
    (elsewhere / "z.log").write_text("x")
    (v / "linked.log").symlink_to(elsewhere / "z.log")  # a linked file is an upload
    (v / "linked_dir").symlink_to(elsewhere)  # a linked folder is not walked into
    found = upload_files(v)
    assert found == _reference(v)
    assert [p.relative_to(v).as_posix() for p in found] == [
        "a/b/c.csv",
        "a/b.log",
        "a-b.log",
        "leaf01_2013-01-02.log.gz",
        "leaf01_2013-01-02.nmea",
        "linked.log",
        "sub/2013/x.log",
    ]
    assert upload_files(tmp_path / "missing") == _reference(tmp_path / "missing") == []
