"""Vehicle shards: a fleet's vehicles fall into a fixed number of buckets by a stable hash of their id.

A fleet of thousands of cars cannot be a Dagster partition dimension of its own (vehicles × days grows
past what Dagster's bookkeeping and UI carry, ../shared/docs/scale-out.md §1), so partitions are
date × shard and the vehicles of a shard ride in run config. The hash must never change for a
deployment: a vehicle's lake objects and its partitions are found by its shard.
"""

from __future__ import annotations

import hashlib
import os

# 4, not 16: from the default start date (2010-12-01) 16 shards carry about 94 000 partition keys per
# asset today, near Dagster's advised 100 000 and past where its UI is known to slow; 4 carry 23 500.
# A large fleet sets more together with EV_ENERGY_START_DATE at its first day (docs/deploy.md).
DEFAULT_SHARDS = 4


def shard_count() -> int:
    """``EV_ENERGY_SHARDS`` (default 4): fixed at deploy; changing it re-homes every vehicle."""
    raw = os.environ.get("EV_ENERGY_SHARDS", str(DEFAULT_SHARDS))
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"EV_ENERGY_SHARDS must be a whole number, got {raw!r}") from None
    if not 1 <= n <= 4096:
        raise ValueError(f"EV_ENERGY_SHARDS must lie in 1..4096, got {n}")
    return n


def shard_of(vehicle_id: str, shards: int | None = None) -> int:
    """The shard of a vehicle: BLAKE2b of its id (stable across processes and Python versions,
    unlike ``hash()``, which is salted per process) modulo the shard count."""
    n = shard_count() if shards is None else shards
    digest = hashlib.blake2b(vehicle_id.encode("utf-8"), digest_size=8).digest()
    return int.from_bytes(digest, "big") % n


def shard_key(shard: int) -> str:
    """The partition key of a shard: ``s00``, ``s01``, ... (sorted like the numbers)."""
    return f"s{shard:02d}"


def shard_keys(shards: int | None = None) -> list[str]:
    """Every shard's partition key, in order."""
    n = shard_count() if shards is None else shards
    return [shard_key(i) for i in range(n)]
