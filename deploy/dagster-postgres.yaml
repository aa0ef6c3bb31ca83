# A shared deployment: runs, events and schedules in PostgreSQL (pip install dagster-postgres==0.29.27,
# the version matching dagster 1.13.27). Copy to $DAGSTER_HOME/dagster.yaml and set the variables.
nux:
  enabled: false

telemetry:
  enabled: false

storage:
  postgres:
    postgres_db:
      hostname:
        env: DAGSTER_PG_HOST
      username:
        env: DAGSTER_PG_USER
      password:
        env: DAGSTER_PG_PASSWORD
      db_name:
        env: DAGSTER_PG_DB
      port: 5432

concurrency:
  pools:
    default_limit: 1
  runs:
    max_concurrent_runs: 8

run_monitoring:
  enabled: true
