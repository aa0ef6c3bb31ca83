"""The executor, chosen by configuration so a deployment can move steps elsewhere without code changes.

``EV_ENERGY_EXECUTOR``:
- ``multiprocess`` (default): each step in its own process on this machine; DuckDB writers are still
  serialized by the ``warehouse`` concurrency pool. The step processes are forked from one server per
  run that imported the code location and the steps' libraries once (:data:`STEP_PRELOAD`), where
  ``forkserver`` exists (Linux, macOS) and ``EV_ENERGY_STEP_START`` does not say ``spawn``; otherwise
  Dagster's default, a fresh interpreter per step (less memory held while the steps run).
- ``in_process``: every step in the run's process (what ``ev-energy run`` uses; least overhead).
- ``k8s``: each step as a Kubernetes job (``pip install dagster-k8s``, configured in the run config).
- ``celery``: each step a Celery task on the workers of ``assets.worker``, through the broker of
  ``EV_ENERGY_CELERY_BROKER`` (Redis; never Celery's default of RabbitMQ on localhost). Steps must then
  share storage: an ``s3://`` HOME (docs/deploy.md). The ``warehouse`` pool still holds one writer.

A cluster distributes whole runs instead (``deploy/dagster-postgres.yaml``: ``CeleryRunLauncher``), with
``in_process`` or ``multiprocess`` inside each run: a run is one shard-day or one vehicle's range and
its steps depend on each other, so step-level distribution buys little.
"""

from __future__ import annotations

import multiprocessing

import dagster as dg

from pipelines import settings

EXECUTORS = ("multiprocess", "in_process", "k8s", "celery")
# What a multiprocess run's fork server imports before it forks the steps. Dagster's default start is
# a fresh interpreter per step, which imported the definitions again, then GX (3 s, scipy with it) in
# the trips, segments and model steps, and statsmodels or matplotlib in the model and report steps:
# most of a scheduled daily's 53-60 s (bench/bench_scheduled_daily.py).
STEP_PRELOAD = (
    "assets.definitions",
    "great_expectations",
    "pipelines.ingest.build",
    "pipelines.models.stage",
    "pipelines.report.stage",
    "statsmodels.regression.linear_model",
)


def executor_from_env() -> dg.ExecutorDefinition:
    """The executor ``EV_ENERGY_EXECUTOR`` names (an optional package for k8s and celery)."""
    name = settings.executor_name()
    if name == "multiprocess":
        if (
            settings.step_start_method() != "forkserver"
            or "forkserver" not in multiprocessing.get_all_start_methods()
        ):
            return dg.multiprocess_executor
        return dg.multiprocess_executor.configured(
            {"start_method": {"forkserver": {"preload_modules": list(STEP_PRELOAD)}}}, name="multiprocess"
        )
    if name == "in_process":
        return dg.in_process_executor
    if name == "k8s":
        return _optional("dagster_k8s", "k8s_job_executor", "dagster-k8s")
    if name == "celery":
        celery = _optional("dagster_celery", "celery_executor", "dagster-celery")
        return celery.configured(
            {"broker": settings.celery_broker(), "backend": settings.celery_backend()}, name="celery"
        )
    raise ValueError(f"EV_ENERGY_EXECUTOR must be one of {', '.join(EXECUTORS)}; got {name!r}")


def _optional(module: str, attribute: str, package: str) -> dg.ExecutorDefinition:
    # Imported on demand: these packages are optional and absent from the default install.
    try:
        imported = __import__(module)
    except ImportError:
        raise ImportError(
            f"EV_ENERGY_EXECUTOR asks for {attribute}, but {package} is not installed: "
            f"pip install {package}==0.29.27 (the version that matches dagster 1.13.27)"
        ) from None
    return getattr(imported, attribute)
