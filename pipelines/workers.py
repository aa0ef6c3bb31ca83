"""The worker processes the ingest and the model fits share: one pool per process, started on first use.

Building vehicle-days and dating new uploads are CPU-bound (inflate, scan, decode) and independent
file by file and day by day, so both cores take them. ``ev-energy run`` calls the telemetry stage
once per vehicle and indexes each vehicle's folder before that: one pool serves them all, and a
started worker has already imported the ingest code and loaded the scan kernel. A stage that is done
with the pool releases it (:func:`release_pool`): a worker that built days holds about 300 MiB, twice
what it started with, and the warehouse steps after it need none; the fork server stays, so the next
stage's workers start in milliseconds with the code already imported.

A worker dies with the process that started it. Its task queue holds both ends of its own pipe, so
a worker whose run was killed alone (the OOM killer takes the largest process, ``kill PID``) never
reads end-of-file and would wait for a task forever, a few hundred MiB each; a watcher thread in
every worker ends it when the owner is gone. What it was writing is a temporary file named with its
pid, which the next run removes (``pipelines.storage``).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import multiprocessing.forkserver
import os
import select
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from typing import Any

_POOLS: dict[int, ProcessPoolExecutor] = {}  # by worker count
# What the fork server imports once for every worker. Not the scan kernel (nor numba, which it
# imports when it first scans): loaded here, its 60 MiB (numba, LLVM) would be shared by the ingest
# workers but held by this server through every later step (docs/ingest.md, Both cores).
# The statsmodels modules a fit reads (imported by the fit itself, not by pipelines.models.api: see
# pipelines.models.fit): 8 MiB here, against 0.2-0.3 s in each worker at its first fit.
FORKSERVER_PRELOAD = (
    "pipelines.ingest.build",
    "pipelines.models.api",
    "pipelines.warehouse.parts",
    "statsmodels.regression.linear_model",
    "statsmodels.stats.outliers_influence",
    "statsmodels.stats.sandwich_covariance",
)

# (function, args) or (function, args, kwargs); the function must be importable (pickled by name)
Task = tuple[Callable[..., Any], tuple] | tuple[Callable[..., Any], tuple, dict]


def forkserver_context() -> multiprocessing.context.BaseContext:
    """The context every worker process of this process is started from: one fork server.

    forkserver, not fork: the caller runs Dagster's and polars' threads, which a forked child would
    inherit mid-lock; the server imports the ingest and model code once (statsmodels and scipy are
    most of it) and forks each worker with it, instead of every worker importing it. The server is
    started by the first process asked of it, with this preload whoever asks first.
    """
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(list(FORKSERVER_PRELOAD))
    return ctx


def start_fork_server() -> None:
    """Start the fork server now rather than with the first pool. Its preload (statsmodels and scipy
    most of it: about 2 s on one core) then runs while the caller imports its own libraries on the
    other core, instead of while the caller waits for its first worker."""
    forkserver_context()
    multiprocessing.forkserver.ensure_running()


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """The process's pool of ``workers`` processes (started now if it is not running)."""
    pool = _POOLS.get(workers)
    if pool is None:
        pool = _POOLS[workers] = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=forkserver_context(),
            initializer=exit_with,
            initargs=(os.getpid(),),
        )
    return pool


def exit_with(owner_pid: int) -> None:
    """Worker initializer: end this process as soon as ``owner_pid`` has exited.

    The worker's parent is the fork server, not the owner, so neither ``getppid`` nor a parent-death
    signal sees the owner go; a pidfd (Linux 5.3+) becomes readable when it exits, else poll.
    """

    def watch() -> None:
        try:
            fd = os.pidfd_open(owner_pid)
        except (AttributeError, OSError):  # not Linux, an old kernel, or the owner is already gone
            fd = None
        if fd is not None:
            select.select([fd], [], [])
        else:
            while _alive(owner_pid):
                time.sleep(1.0)
        os._exit(70)  # nobody will read this worker's results: stop now, skip the pool's clean-up

    threading.Thread(target=watch, name="exit-with-owner", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, owned by someone else
        return True
    return True


def drop_pool(workers: int) -> None:
    """Forget a pool a crashed worker broke; the next :func:`shared_pool` starts a fresh one."""
    pool = _POOLS.pop(workers, None)
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


def release_pool(workers: int) -> None:
    """Stop the pool of ``workers`` processes once its tasks are done (idle workers hold memory); the
    next :func:`shared_pool` forks fresh ones from the fork server."""
    pool = _POOLS.pop(workers, None)
    if pool is not None:
        pool.shutdown(wait=True)


@contextmanager
def worker_pool(workers: int, tasks: int, min_tasks: int = 2) -> Iterator[ProcessPoolExecutor | None]:
    """The shared pool for ``tasks`` tasks, or None to run them in this process.

    In this process when ``workers`` < 2 or there are fewer than ``min_tasks`` tasks: starting workers
    would cost more than they save. A pool a crashed worker broke is dropped (the caller fails with
    the cause; the next call starts a fresh one). Released when the block is done: its idle workers
    would hold their memory through the stages after it.
    """
    if workers < 2 or tasks < min_tasks:
        yield None
        return
    try:
        yield shared_pool(workers)
    except BrokenProcessPool:
        drop_pool(workers)
        raise
    release_pool(workers)


def release_memory() -> None:
    """Give the memory this process freed back to the system: glibc keeps freed heap and thread-arena
    pages (a vehicle-day's arrays, the inflate and scan threads' buffers) for reuse, and pyarrow's
    pool its freed blocks, so a worker held its largest task's memory through every later one."""
    if _LIBC is not None:
        _LIBC.malloc_trim(0)
    pa = sys.modules.get("pyarrow")  # only if a task used it
    if pa is not None:
        pa.default_memory_pool().release_unused()


def _load_libc() -> ctypes.CDLL | None:
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.malloc_trim  # noqa: B018 - glibc only (not musl, not macOS)
    except (OSError, AttributeError):
        return None
    return libc


_LIBC = _load_libc()


def run_released(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` in a worker, then :func:`release_memory`: what a task freed does not
    stay in the worker while it waits for, or runs, the next one."""
    try:
        return fn(*args, **kwargs)
    finally:
        release_memory()


def call(task: Task) -> Any:
    """Run one task here."""
    fn, args, *kw = task
    return fn(*args, **(kw[0] if kw else {}))


def in_order(pool: Executor | None, tasks: Iterable[Task], ahead: int) -> Iterator[Any]:
    """The results of ``tasks`` in their order; in ``pool`` at most ``ahead`` of them run ahead of the
    consumer (bounded memory); without a pool each runs here when its result is wanted.

    A consumer that stops early (an exception) leaves no work behind: the tasks still queued are
    cancelled.
    """
    if pool is None:
        for task in tasks:
            yield call(task)
        return
    window: deque[Future] = deque()
    try:
        for fn, args, *kw in tasks:
            window.append(pool.submit(run_released, fn, *args, **(kw[0] if kw else {})))
            if len(window) >= max(1, ahead):
                yield window.popleft().result()
        while window:
            yield window.popleft().result()
    finally:
        for f in window:
            f.cancel()
