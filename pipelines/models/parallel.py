"""The independent fits of ``fit_all`` on several cores, results in the order they were asked for.

A fit key's screening loop and a model's cross-validation are pure functions of their inputs, so
they run anywhere and give the same floats: what changes with the number of workers is only where
they run, never what comes back or in which order (``fit_all`` assembles the tables from the list).
Processes, not threads: the fits are pandas and statsmodels bookkeeping around small least-squares
problems, which hold the GIL (``bench/bench_models.py`` measures both). The processes are the ones
the ingest uses (``pipelines.workers``), so a run starts one pool for both stages.
"""

from __future__ import annotations

from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pipelines.workers import Task, in_order, worker_pool

# Tasks sent ahead of the result being waited for, per worker: enough that a long task at the head
# (a cross-validation) leaves the other workers queued work, few enough that the tasks' inputs,
# built as they are sent, stay a handful at a time (``fit_all`` cuts each scope's segments then).
AHEAD_PER_WORKER = 4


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
    ahead = AHEAD_PER_WORKER * max(1, workers)
    if kind == "thread" and workers > 1 and count > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(in_order(pool, tasks, ahead))
    with worker_pool(workers, count) as pool:
        return list(in_order(pool, tasks, ahead))
