# A Dagster instance on Kubernetes (documented and configured, not tested here: no cluster can run on
# the project's machines). Runs and events in PostgreSQL as in deploy/dagster-postgres.yaml; each run
# becomes a Kubernetes Job in the image that holds this repository (pip install dagster-k8s==0.29.27).
# The lake and published/ on S3 (EV_ENERGY_HOME=s3://bucket/prefix) are what makes the pods stateless
# but for the warehouse writer: give the pods EV_ENERGY_WAREHOUSE on a persistent volume, and keep the
# "warehouse" pool at 1 (docs/deploy.md).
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

run_coordinator:
  module: dagster.core.run_coordinator
  class: QueuedRunCoordinator

run_launcher:
  module: dagster_k8s
  class: K8sRunLauncher
  config:
    job_namespace:
      env: EV_ENERGY_K8S_NAMESPACE
    job_image:
      env: EV_ENERGY_K8S_IMAGE
    service_account_name: ev-energy
    instance_config_map: ev-energy-dagster-instance
    load_incluster_config: true
    env_vars:
      - EV_ENERGY_HOME
      - EV_ENERGY_LANDING
      - EV_ENERGY_WAREHOUSE
      - EV_ENERGY_S3_ENDPOINT
      - AWS_ACCESS_KEY_ID
      - AWS_SECRET_ACCESS_KEY
      - DAGSTER_PG_HOST
      - DAGSTER_PG_PORT
      - DAGSTER_PG_USER
      - DAGSTER_PG_PASSWORD
      - DAGSTER_PG_DB
    volume_mounts:
      - name: warehouse
        mountPath: /var/lib/ev-energy
    volumes:
      - name: warehouse
        persistentVolumeClaim:
          claimName: ev-energy-warehouse

concurrency:
  pools:
    default_limit: 1
  runs:
    max_concurrent_runs: 16
    # One run per shard at a time (the tag ev-energy/shard, assets/partitions.py): runs of one shard
    # read, replace and write the same shard-day lake objects, and the lock that serialises them on one
    # host (HOME/.state/locks) does not reach across hosts. Runs of different shards still run at once.
    tag_concurrency_limits:
      - key: ev-energy/shard
        value:
          applyLimitPerUniqueValue: true
        limit: 1

run_monitoring:
  enabled: true
  start_timeout_seconds: 600
  poll_interval_seconds: 60

run_retries:
  enabled: true
  max_retries: 2
  retry_on_asset_or_op_failure: false
