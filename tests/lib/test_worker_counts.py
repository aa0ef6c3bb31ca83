"""Worker counts: what the settings allow, and none inside a process that may not start children."""

from __future__ import annotations

import multiprocessing

import pytest

from pipelines import settings


def _counts(queue) -> None:
    queue.put((settings.ingest_workers(), settings.model_workers(), settings.warehouse_workers()))


@pytest.mark.parametrize("daemon, expected", [(False, (3, 3, 3)), (True, (1, 1, 1))])
def test_a_daemonic_process_such_as_a_celery_worker_works_in_process(monkeypatch, daemon, expected):
    # A run inside a Celery prefork worker failed with "daemonic processes are not allowed to have
    # children" when the model stage started its pool; such a process must count one worker.
    monkeypatch.setenv("EV_ENERGY_INGEST_WORKERS", "3")
    monkeypatch.setenv("EV_ENERGY_MODEL_WORKERS", "3")
    monkeypatch.setenv("EV_ENERGY_WAREHOUSE_WORKERS", "3")
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_counts, args=(queue,), daemon=daemon)
    proc.start()
    counts = queue.get(timeout=60)
    proc.join(timeout=60)
    assert counts == expected


def test_a_bad_count_is_refused_by_name(monkeypatch):
    monkeypatch.setenv("EV_ENERGY_MODEL_WORKERS", "zero")
    with pytest.raises(ValueError, match="EV_ENERGY_MODEL_WORKERS must be a whole number"):
        settings.model_workers()
