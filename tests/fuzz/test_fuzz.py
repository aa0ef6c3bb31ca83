"""A sample of the fuzz corpus through the ingest stage (issue 14); the whole loop is bench/fuzz_check.py."""

from __future__ import annotations

import shutil
from pathlib import Path

import polars as pl
import pytest

from .check import good_telemetry, ingest, run_ingest_case
from .corpus import MUTATIONS, Case, Seed, cases, write_seeds

# Every 4th of 120 cases (the corpus cycles over its 9 seeds x 11 mutations): 30 cases, 4 being prime
# to 9, every seed and every mutation among them.
SAMPLE_EVERY, SAMPLE_OF = 4, 120


@pytest.fixture(scope="module")
def corpus(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Seed], pl.DataFrame]:
    root = tmp_path_factory.mktemp("fuzz")
    seeds = write_seeds(root / "seeds")
    good_root = root / "seeds" / "good"
    clean = root / "clean"
    shutil.copytree(good_root, clean / "landing")
    ingest(clean / "landing", clean / "home")
    return good_root, seeds, good_telemetry(clean / "home")


def _sample(good_root: Path, seeds: dict[str, Seed]) -> list[Case]:
    every = list(cases(good_root, seeds, SAMPLE_OF, seed=14, gigantic_mb=8))
    return every[::SAMPLE_EVERY]


def test_the_sample_covers_every_mutation_and_format(
    corpus: tuple[Path, dict[str, Seed], pl.DataFrame],
) -> None:
    good_root, seeds, reference = corpus
    sample = _sample(good_root, seeds)
    assert {c.mutation for c in sample} == set(MUTATIONS)
    assert {c.fmt for c in sample} == set(seeds)
    assert reference.height > 1000  # the good vehicle drove


def test_hostile_inputs_crash_nothing_and_lose_no_good_data(
    corpus: tuple[Path, dict[str, Seed], pl.DataFrame], tmp_path: Path
) -> None:
    good_root, seeds, reference = corpus
    failures = []
    for case in _sample(good_root, seeds):
        verdict = run_ingest_case(case, tmp_path / case.name, reference)
        if not verdict.ok:
            failures.append(
                (case.name, verdict.crash, verdict.unnamed, verdict.raw_changed, verdict.good_lost)
            )
        shutil.rmtree(tmp_path / case.name, ignore_errors=True)
    assert failures == []


def test_a_refused_file_is_named(corpus: tuple[Path, dict[str, Seed], pl.DataFrame], tmp_path: Path) -> None:
    good_root, seeds, _ = corpus
    landing, home = tmp_path / "landing", tmp_path / "home"
    shutil.copytree(good_root, landing)
    (landing / "fuzz").mkdir()
    (landing / "fuzz" / "drive.blf").write_bytes(seeds["blf"].files["drive.blf"][:100])
    messages, _ = ingest(landing, home)
    assert any("fuzz" in m and "drive.blf" in m for m in messages), messages
