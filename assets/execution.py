"""The executor, chosen by configuration so a deployment can move steps elsewhere without code changes.

``EV_ENERGY_EXECUTOR``:
- ``multiprocess`` (default): each step in its own process on this machine; DuckDB writers are still
  serialized by the ``warehouse`` concurrency pool.
- ``in_process``: every step in the run's process (what ``ev-energy run`` uses; least overhead).
- ``k8s``: each step as a Kubernetes job (``pip install dagster-k8s``, configured in the run config).
- ``celery``: steps on Celery workers (``pip install dagster-celery``).
"""

from __future__ import annotations

import dagster as dg

from pipelines import settings

EXECUTORS = ("multiprocess", "in_process", "k8s", "celery")


def executor_from_env() -> dg.ExecutorDefinition:
    """The executor ``EV_ENERGY_EXECUTOR`` names (an optional package for k8s and celery)."""
    name = settings.executor_name()
    if name == "multiprocess":
        return dg.multiprocess_executor
    if name == "in_process":
        return dg.in_process_executor
    if name == "k8s":
        return _optional("dagster_k8s", "k8s_job_executor", "dagster-k8s")
    if name == "celery":
        return _optional("dagster_celery", "celery_executor", "dagster-celery")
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
