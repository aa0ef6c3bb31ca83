"""The worker processes the ingest shares: one pool per process, started on first use and kept.

Building vehicle-days and dating new uploads are CPU-bound (inflate, scan, decode) and independent
file by file and day by day, so both cores take them. ``ev-energy run`` calls the telemetry stage
once per vehicle and indexes each vehicle's folder before that: one pool serves them all, and a
started worker has already imported the ingest code and loaded the scan kernel.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

_POOLS: dict[int, ProcessPoolExecutor] = {}  # by worker count


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """The process's pool of ``workers`` processes (started now if it is not running)."""
    pool = _POOLS.get(workers)
    if pool is None:
        # forkserver, not fork: the caller runs Dagster's and polars' threads, which a forked child
        # would inherit mid-lock; the server imports the ingest code once and forks each worker
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["pipelines.ingest.build"])
        pool = _POOLS[workers] = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    return pool


def drop_pool(workers: int) -> None:
    """Forget a pool a crashed worker broke; the next :func:`shared_pool` starts a fresh one."""
    pool = _POOLS.pop(workers, None)
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)
