"""The independent fits of ``fit_all`` on several cores, results in the order they were asked for.

A fit key's screening loop and a model's cross-validation are pure functions of their inputs, so
they run anywhere and give the same floats: what changes with the number of workers is only where
they run, never what comes back or in which order (``fit_all`` assembles the tables from the list).
Processes, not threads: the fits are pandas and statsmodels bookkeeping around small least-squares
problems, which hold the GIL (``bench/bench_models.py`` measures both). The processes are the ones
the ingest uses (``pipelines.workers``), so a run starts one pool for both stages.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from pipelines.workers import drop_pool, release_pool, shared_pool

# (function, args) or (function, args, kwargs); the function must be importable (pickled by name)
Task = tuple[Callable[..., Any], tuple] | tuple[Callable[..., Any], tuple, dict]


def run(tasks: Sequence[Task], workers: int, kind: str = "process") -> list[Any]:
    """Run ``tasks``; the results in the order of ``tasks``.

    ``workers`` <= 1 (or a single task) runs them here, one after the other. ``kind``: "process" (the
    shared worker pool) or "thread" (a thread pool of this process, for comparison). A worker that
    dies breaks the pool: it is dropped (the next run starts a fresh one) and the error is raised.
    """
    if workers <= 1 or len(tasks) <= 1:
        return [_call(task) for task in tasks]
    if kind == "thread":
        with ThreadPoolExecutor(max_workers=workers) as pool:
            return _gather(pool, tasks)
    if kind != "process":
        raise ValueError(f"kind must be 'process' or 'thread', got {kind!r}")
    try:
        results = _gather(shared_pool(workers), tasks)
    except BrokenProcessPool:
        drop_pool(workers)
        raise
    release_pool(workers)  # idle, its workers would hold their memory through the report
    return results


def _call(task: Task) -> Any:
    fn, args, *kw = task
    return fn(*args, **(kw[0] if kw else {}))


def _gather(pool: Executor, tasks: Sequence[Task]) -> list[Any]:
    futures = []
    for task in tasks:
        fn, args, *kw = task
        futures.append(pool.submit(fn, *args, **(kw[0] if kw else {})))
    try:
        return [f.result() for f in futures]
    finally:
        for f in futures:  # an error in one task: the others are not waited for
            f.cancel()
