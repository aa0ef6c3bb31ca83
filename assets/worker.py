"""The Celery app of ev-energy's workers: ``celery -A assets.worker worker -Q dagster``.

Both the run launcher of ``deploy/dagster-postgres.yaml`` (whole runs: the ``execute_job`` and
``resume_job`` tasks) and ``EV_ENERGY_EXECUTOR=celery`` (single steps: ``execute_plan``) send their tasks
here. The broker and result backend come from ``EV_ENERGY_CELERY_BROKER`` / ``EV_ENERGY_CELERY_BACKEND``,
the same settings the launcher's yaml and the executor read, so the three always meet on one broker
(dagster-celery's own worker command would write them into a generated module instead).

A worker needs the environment of the code location (``EV_ENERGY_HOME``, ``EV_ENERGY_LANDING``,
``EV_ENERGY_WAREHOUSE``, the AWS variables, ``DAGSTER_PG_*``) and the venv's ``bin/`` on ``PATH``.
"""

from __future__ import annotations

from dagster_celery.config import DEFAULT_CONFIG
from dagster_celery.make_app import make_app
from dagster_celery.tasks import create_execute_job_task, create_resume_job_task, create_task

from pipelines import settings

QUEUE = "dagster"

app = make_app(
    {
        "broker": settings.celery_broker(),
        "backend": settings.celery_backend(),
        "include": [],
        "config_source": dict(DEFAULT_CONFIG),
        "task_default_queue": QUEUE,
    }
)

execute_plan = create_task(app)
execute_job = create_execute_job_task(app)
resume_job = create_resume_job_task(app)
