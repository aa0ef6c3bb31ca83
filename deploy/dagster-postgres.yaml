# A cluster's Dagster instance: runs, events, schedules and the concurrency pools in PostgreSQL, runs
# queued by the daemon and launched as Celery tasks on workers (Redis broker). A new DAGSTER_HOME is
# seeded with this file when EV_ENERGY_INSTANCE=postgres (pipelines.settings.prepare_dagster_home); every
# value below is read from the environment by Dagster itself, so one file serves every host:
#   DAGSTER_PG_HOST, DAGSTER_PG_PORT, DAGSTER_PG_USER, DAGSTER_PG_PASSWORD, DAGSTER_PG_DB
#   EV_ENERGY_CELERY_BROKER, EV_ENERGY_CELERY_BACKEND  (e.g. redis://redis:6379/0 and redis://redis:6379/1)
# Workers: `celery -A assets.worker worker -Q dagster` with the same environment (docs/deploy.md).
# Kubernetes instead of Celery: deploy/dagster-k8s.yaml.
nux:
  enabled: false

telemetry:
  enabled: false

storage:
  postgres:
    postgres_db:
      hostname:
        env: DAGSTER_PG_HOST
      port:
        env: DAGSTER_PG_PORT
      username:
        env: DAGSTER_PG_USER
      password:
        env: DAGSTER_PG_PASSWORD
      db_name:
        env: DAGSTER_PG_DB
      # SQLAlchemy 2.1 reads a bare postgresql:// with psycopg 3; dagster-postgres installs psycopg2.
      scheme: postgresql+psycopg2

# The daemon dequeues runs (at most max_concurrent_runs at once, below) and hands them to the launcher.
run_coordinator:
  module: dagster.core.run_coordinator
  class: QueuedRunCoordinator

run_launcher:
  module: dagster_celery.launcher
  class: CeleryRunLauncher
  config:
    broker:
      env: EV_ENERGY_CELERY_BROKER
    backend:
      env: EV_ENERGY_CELERY_BACKEND
    default_queue: dagster

concurrency:
  pools:
    # "warehouse" serializes every DuckDB writer across all workers: the slots live in PostgreSQL.
    default_limit: 1
  runs:
    max_concurrent_runs: 8
    # One run per shard at a time (the tag ev-energy/shard, assets/partitions.py): runs of one shard
    # read, replace and write the same shard-day lake objects, and the lock that serialises them on one
    # host (HOME/.state/locks) does not reach across hosts. Runs of different shards still run at once.
    tag_concurrency_limits:
      - key: ev-energy/shard
        value:
          applyLimitPerUniqueValue: true
        limit: 1

# Celery acknowledges a task when a worker takes it, so a worker that dies takes its run with it.
# The daemon's run monitoring asks the result backend about every started run: a run whose task failed
# or vanished is resumed (CeleryRunLauncher supports resume) up to max_resume_run_attempts, a run that
# never started within start_timeout_seconds is failed, and a failed run is retried as a new run.
run_monitoring:
  enabled: true
  start_timeout_seconds: 300
  max_resume_run_attempts: 2
  poll_interval_seconds: 30

run_retries:
  enabled: true
  max_retries: 2
  # A step that failed on bad data fails again: retry only what a lost worker interrupted.
  retry_on_asset_or_op_failure: false
