"""Run one fuzz case through the ingest stage (or the whole `ev-energy run`) and judge it.

A case passes when nothing raised (``crash`` holds the traceback otherwise), every refused or failing
fuzz file is named in what the run said (``unnamed``), the raw files are byte-identical afterwards
(``raw_changed``) and the good vehicle's telemetry (or, for a full run, its trips) equals the clean
run's (``good_lost``).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import subprocess
import sys
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import duckdb
import polars as pl

from pipelines.ingest.lake import lake_vehicle_days, vehicle_rows
from pipelines.ingest.stage import ingest_vehicle_days
from pipelines.landing import days_with_data
from pipelines.layout import HomeLayout

from .corpus import FUZZ, GOOD, Case


class ListLog:
    """A logger that keeps every message (the stage's ``log``)."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def error(self, text: str) -> None:
        """Keep an error (and, as the aliases below, any other level)."""
        self.lines.append(text)

    warning = info = debug = error


@dataclass
class Verdict:
    """What one case did."""

    name: str
    crash: str | None = None
    unnamed: list[str] = field(default_factory=list)
    raw_changed: list[str] = field(default_factory=list)
    good_lost: bool = False
    messages: int = 0

    @property
    def ok(self) -> bool:
        """The case passed every check."""
        return self.crash is None and not self.unnamed and not self.raw_changed and not self.good_lost


def hash_tree(root: Path) -> dict[str, str]:
    """Every entry under ``root`` without following links: file bytes, link targets, other kinds by type."""
    out = {}
    for dirpath, dirs, files in os.walk(os.fsencode(root)):
        for name in dirs + files:
            path = os.path.join(dirpath, name)
            st = os.lstat(path)
            key = os.fsdecode(os.path.relpath(path, os.fsencode(root)))
            if stat.S_ISLNK(st.st_mode):
                out[key] = "link:" + os.fsdecode(os.readlink(path))
            elif stat.S_ISREG(st.st_mode):
                digest = hashlib.sha256()
                with open(path, "rb") as f:
                    while chunk := f.read(1 << 20):
                        digest.update(chunk)
                out[key] = f"{st.st_size}:{digest.hexdigest()}:{st.st_mtime_ns}"
            elif not stat.S_ISDIR(st.st_mode):
                out[key] = f"mode:{stat.S_IFMT(st.st_mode)}"
    return out


def good_telemetry(home: Path) -> pl.DataFrame:
    """The good vehicle's telemetry as ingest wrote it, sorted."""
    lake = HomeLayout(home).lake
    days = lake_vehicle_days(lake.root).get(GOOD, [])
    parts = [pl.from_arrow(vehicle_rows(lake.partition(GOOD, d), GOOD)) for d in days]
    return pl.concat(parts).sort("ts") if parts else pl.DataFrame()


def ingest(landing: Path, home: Path) -> tuple[list[str], object]:
    """The CLI's first two steps without Dagster: find the days, run the ingest stage; the messages."""
    log = ListLog()
    found = days_with_data(landing, home)
    result = ingest_vehicle_days(landing, home, dict(found), run_id="fuzz", log=log)
    messages = [*log.lines, *map(str, found.refused), *result.warnings]
    messages += [f"{k}: {v}" for k, v in {**result.quarantined, **result.refused}.items()]
    return messages, result


def _unnamed(messages: list[str], home: Path) -> list[str]:
    """The fuzz vehicle's files that gave no data and that no message names (a silent refusal)."""
    index = HomeLayout(home).file_index(FUZZ)
    if not index.exists():  # the folder was refused whole (its vehicle.toml): named by the refusal
        return [] if any(m.startswith(FUZZ) for m in messages) else ["(the fuzz folder)"]
    files = json.loads(index.read_text())["files"]
    silent = []
    for name, entry in files.items():
        unused = entry["format"] is None or entry["start_us"] is None
        if unused and entry["format"] != "tum_overview" and not any(name in m for m in messages):
            silent.append(name)
    return silent


def run_ingest_case(case: Case, work: Path, reference: pl.DataFrame) -> Verdict:
    """Write the case under ``work``, run the ingest stage on it, judge it against the clean telemetry."""
    landing, home = work / "landing", work / "home"
    verdict = Verdict(case.name)
    try:
        case.write(landing)
        before = hash_tree(landing)
        messages, _ = ingest(landing, home)
        verdict.messages = len(messages)
        verdict.unnamed = _unnamed(messages, home)
        after = hash_tree(landing)
        verdict.raw_changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
        got = good_telemetry(home)
        verdict.good_lost = not got.equals(reference)
    except Exception:  # the point of the fuzzing: any exception is a crash, recorded with its traceback
        verdict.crash = traceback.format_exc()
    return verdict


def good_trips(home: Path) -> list[tuple]:
    """The good vehicle's trips from the published warehouse (id, distance, energy), sorted."""
    con = duckdb.connect(str(HomeLayout(home).warehouse), read_only=True)
    try:
        return con.execute(
            "SELECT trip_id, distance_km, energy_kwh FROM trips WHERE vehicle_id = ? ORDER BY trip_id", [GOOD]
        ).fetchall()
    finally:
        con.close()


def run_full_case(case: Case, work: Path, reference: list[tuple]) -> Verdict:
    """Write the case, run `ev-energy run` on it: exit 0 (data refused is no failure), no traceback,
    raw files unchanged, the good vehicle's trips as in the clean run."""
    landing, home = work / "landing", work / "home"
    verdict = Verdict(case.name)
    case.write(landing)
    before = hash_tree(landing)
    env = {k: v for k, v in os.environ.items() if k != "DAGSTER_HOME"}
    env["EV_ENERGY_START_DATE"] = "2013-01-01"
    cmd = [
        str(Path(sys.executable).with_name("ev-energy")),
        "run",
        "--landing",
        str(landing),
        "--home",
        str(home),
    ]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, errors="replace", timeout=900)
    out = proc.stdout + proc.stderr
    if proc.returncode != 0 or "Traceback" in out:
        verdict.crash = f"exit {proc.returncode}\n{out[-4000:]}"
    log = max(HomeLayout(home).logs_dir.glob("run-*.log"), default=None)
    messages = log.read_text(errors="replace").splitlines() if log else []
    verdict.messages = len(messages)
    verdict.unnamed = _unnamed(messages, home)
    after = hash_tree(landing)
    verdict.raw_changed = sorted(k for k in before.keys() | after.keys() if before.get(k) != after.get(k))
    verdict.good_lost = HomeLayout(home).warehouse.exists() and good_trips(home) != reference
    return verdict
