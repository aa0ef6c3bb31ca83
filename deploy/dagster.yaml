# The Dagster instance for one machine (SQLite under $DAGSTER_HOME). scripts/ui.sh copies it into
# $DAGSTER_HOME when none is there. For a shared deployment use deploy/dagster-postgres.yaml.

# The UI's first-visit dialog blocks clicks in browser tests and adds nothing here.
nux:
  enabled: false

telemetry:
  enabled: false

concurrency:
  pools:
    # Pools not listed below are unbounded; "warehouse" serializes every DuckDB writer: DuckDB allows
    # one writing process per file, so two parallel runs must never write it at once.
    default_limit: 1
  runs:
    max_concurrent_runs: 4

run_monitoring:
  enabled: true
