#!/usr/bin/env bash
# Open the Dagster UI (and run its daemon: schedules, sensors, backfills) on this project.
# The landing zone and outputs default to data/; DAGSTER_HOME to HOME/.dagster, the instance
# `ev-energy run` and scripts/demo.sh record in (pipelines/settings.py), so the UI shows their runs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export EV_ENERGY_LANDING="${EV_ENERGY_LANDING:-$PWD/data/landing}"
export EV_ENERGY_HOME="${EV_ENERGY_HOME:-$PWD/data/home}"
# Created and seeded with deploy/dagster.yaml when new.
DAGSTER_HOME="$(.venv/bin/python -c 'from pipelines import settings; print(settings.prepare_dagster_home())')"
export DAGSTER_HOME
# Runs the UI and its daemon create write one planned event per asset, not per partition, and a
# step's partition materializations in batches
# (pipelines/settings.py, DAGSTER_DEFAULTS, says why).
export DAGSTER_EMIT_PARTITION_SUBSET_IN_PLANNED_EVENTS="${DAGSTER_EMIT_PARTITION_SUBSET_IN_PLANNED_EVENTS:-true}"
export DAGSTER_EVENT_BATCH_SIZE="${DAGSTER_EVENT_BATCH_SIZE:-1000}"
exec .venv/bin/dagster dev -w workspace.yaml "$@"
