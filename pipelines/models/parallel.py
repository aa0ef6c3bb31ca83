"""The independent fits of ``fit_all`` on several cores, results in the order they were asked for.

A fit key's screening loop and a model's cross-validation are pure functions of their inputs, so
they run anywhere and give the same floats: what changes with the number of workers is only where
they run, never what comes back or in which order (``fit_all`` assembles the tables from the list).
Processes, not threads: the fits are pandas and statsmodels bookkeeping around small least-squares
problems, which hold the GIL (``bench/bench_models.py`` measures both). The processes are the ones
the ingest uses (``pipelines.workers``), so a run starts one pool for both stages.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from pipelines.workers import Task, in_order, worker_pool


def run(tasks: Sequence[Task], workers: int, kind: str = "process") -> list[Any]:
    """Run ``tasks``; the results in the order of ``tasks``.

    ``workers`` <= 1 (or a single task) runs them here, one after the other. ``kind``: "process" (the
    shared worker pool, :func:`pipelines.workers.worker_pool`) or "thread" (a thread pool of this
    process, for comparison). A worker that dies breaks the pool: it is dropped (the next run starts a
    fresh one) and the error is raised.
    """
    if kind not in ("process", "thread"):
        raise ValueError(f"kind must be 'process' or 'thread', got {kind!r}")
    if kind == "thread" and workers > 1 and len(tasks) > 1:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return list(in_order(pool, tasks, len(tasks)))
    with worker_pool(workers, len(tasks)) as pool:
        return list(in_order(pool, tasks, len(tasks)))
