#!/usr/bin/env bash
# The demo: set up the environment, simulate the paper's vehicle (one 2012 Leaf, 2013-2014, 1 Hz)
# and run the whole pipeline on it. Outputs under data/ (override with EV_ENERGY_LANDING,
# EV_ENERGY_HOME, EV_ENERGY_TRUTH). Rerunning reuses the simulated data and replaces the outputs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

landing="${EV_ENERGY_LANDING:-data/landing}"
truth="${EV_ENERGY_TRUTH:-data/truth}"
home="${EV_ENERGY_HOME:-data/home}"
seed="${EV_ENERGY_SEED:-0}"

stamp="$truth/.simulated"
want="seed=$seed vehicles=1 start=2013-01-01 end=2014-12-31 rate=1hz"
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  rm -rf "$landing" "$truth"
  .venv/bin/ev-energy simulate --out "$landing" --truth "$truth" --seed "$seed"
  echo "$want" > "$stamp"
else
  echo "Simulated data already in $landing ($want); reusing it."
fi
.venv/bin/ev-energy run --landing "$landing" --home "$home"
