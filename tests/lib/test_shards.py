"""Vehicle shards: stable across processes, spread evenly, configured from the environment."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter

import pytest

from pipelines.shards import DEFAULT_SHARDS, shard_count, shard_key, shard_keys, shard_of


def test_shard_is_stable_across_processes():
    # Python's hash() is salted per process; the shard must not be.
    ids = [f"car-{i}" for i in range(50)]
    here = [shard_of(v, 16) for v in ids]
    code = "from pipelines.shards import shard_of; print([shard_of(f'car-{i}', 16) for i in range(50)])"
    there = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert there.stdout.strip() == str(here)


def test_shards_spread_a_fleet_evenly():
    counts = Counter(shard_of(f"VIN{i:06d}", 16) for i in range(16_000))
    assert set(counts) == set(range(16))
    # 1000 expected per shard; a binomial sd is about 31, so ±15 % is far outside chance.
    assert max(counts.values()) < 1150 and min(counts.values()) > 850


def test_shard_keys_sort_like_numbers():
    keys = shard_keys(12)
    assert keys == sorted(keys) and keys[0] == "s00" and keys[-1] == "s11" == shard_key(11)


def test_shard_count_from_environment(monkeypatch):
    monkeypatch.delenv("EV_ENERGY_SHARDS", raising=False)
    assert shard_count() == DEFAULT_SHARDS == 4  # under 100 000 keys per asset for decades (docs/deploy.md)
    monkeypatch.setenv("EV_ENERGY_SHARDS", "4")
    assert shard_count() == 4 and len(shard_keys()) == 4
    assert all(0 <= shard_of(f"v{i}") < 4 for i in range(100))
    monkeypatch.setenv("EV_ENERGY_SHARDS", "zero")
    with pytest.raises(ValueError, match="EV_ENERGY_SHARDS"):
        shard_count()
    monkeypatch.setenv("EV_ENERGY_SHARDS", "0")
    with pytest.raises(ValueError, match=r"1\.\.4096"):
        shard_count()
