#!/usr/bin/env bash
# Open the Dagster UI (and run its daemon: schedules, sensors, backfills) on this project.
# DAGSTER_HOME defaults to .dagster_home/; the landing zone and outputs to data/ (see README).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export DAGSTER_HOME="${DAGSTER_HOME:-$PWD/.dagster_home}"
mkdir -p "$DAGSTER_HOME"
[ -f "$DAGSTER_HOME/dagster.yaml" ] || cp deploy/dagster.yaml "$DAGSTER_HOME/dagster.yaml"
export EV_ENERGY_LANDING="${EV_ENERGY_LANDING:-$PWD/data/landing}"
export EV_ENERGY_HOME="${EV_ENERGY_HOME:-$PWD/data/home}"
exec .venv/bin/dagster dev -w workspace.yaml "$@"
