"""The independent fits of ``fit_all`` on several cores, results in the order they were asked for.

A fit key's screening loop and a model's cross-validation are pure functions of their inputs, so
they run anywhere and give the same floats: what changes with the number of workers is only where
they run, never what comes back or in which order (``fit_all`` assembles the tables from the list).
Processes, not threads: the fits are pandas and statsmodels bookkeeping around small least-squares
problems, which hold the GIL (``bench/bench_models.py`` measures both). The processes are the ones
the ingest uses (``pipelines.workers``), so a run starts one pool for both stages.

Every fit runs with BLAS on one thread (:func:`single_threaded_blas`), here and in the workers.
OpenBLAS splits a product across its threads and adds the partial results in an order that depends
on how many there are, so the same fit gave other last bits on a machine with other cores (r2, the
standard errors, Cook's distances of the two-year default differed with 1 thread against 2). And the
problems are small: on two cores each worker's second BLAS thread only waited for a core (fit_all of
the two-year default on 2 workers: 8.3-10.4 s with one BLAS thread, 15.2-27.1 s with two).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

from pipelines.workers import Task, in_order, worker_pool

# Tasks sent ahead of the result being waited for, per worker: enough that a long task at the head
# (a cross-validation) leaves the other workers queued work, few enough that the tasks' inputs,
# built as they are sent, stay a handful at a time (``fit_all`` cuts each scope's segments then).
AHEAD_PER_WORKER = 4


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the body with every loaded BLAS (numpy's and scipy's OpenBLAS) on one thread, then restore."""
    from threadpoolctl import threadpool_limits  # why: only the fits need it, not the definitions

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _on_one_blas_thread(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
    with single_threaded_blas():
        return fn(*args, **kwargs)


def run(tasks: Iterable[Task], workers: int, count: int | None = None, kind: str = "process") -> list[Any]:
    """Run ``tasks``; the results in the order of ``tasks``.

    ``tasks`` may be a generator (``count``: how many it gives): each task is taken from it only when
    it is sent to a worker. ``workers`` <= 1 (or a single task) runs them here, one after the other.
    ``kind``: "process" (the shared worker pool, :func:`pipelines.workers.worker_pool`) or "thread" (a
    thread pool of this process, for comparison). A worker that dies breaks the pool: it is dropped
    (the next run starts a fresh one) and the error is raised.
    """
    if kind not in ("process", "thread"):
        raise ValueError(f"kind must be 'process' or 'thread', got {kind!r}")
    if count is None:
        tasks = list(tasks)
        count = len(tasks)
    tasks = ((_on_one_blas_thread, (fn, *args), *kw) for fn, args, *kw in tasks)
    ahead = AHEAD_PER_WORKER * max(1, workers)
    if kind == "thread" and workers > 1 and count > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(in_order(pool, tasks, ahead))
    with worker_pool(workers, count) as pool:
        return list(in_order(pool, tasks, ahead))
