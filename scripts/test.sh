#!/usr/bin/env bash
# The test suite: set up the environment (and Debian's chromium for the browser tests, redis-server and
# postgresql for the cluster test, when running as root with apt available), lint, then pytest. Extra
# arguments go to pytest. The cluster test starts its own servers on 127.0.0.1 (tests/services.py);
# the packages' own services are not started.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

if [ ! -x /usr/bin/chromium ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "Installing Debian's chromium for the browser tests..."
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || echo "chromium could not be installed: browser tests will be skipped" >&2
fi

if { ! command -v redis-server >/dev/null 2>&1 || ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; } \
  && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
  echo "Installing Debian's redis-server and postgresql for the cluster test..."
  # policy-rc.d 101: install the packages without starting their system services (the test starts its own).
  policy=/usr/sbin/policy-rc.d
  [ -e "$policy" ] || { printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && added_policy=1; }
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq redis-server postgresql >/dev/null) \
    || echo "redis-server/postgresql could not be installed: the cluster test will be skipped (fails under CI=true)" >&2
  [ -z "${added_policy:-}" ] || rm -f "$policy"
fi

.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/pytest "$@"
