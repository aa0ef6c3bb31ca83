#!/usr/bin/env bash
# Create (or refresh) .venv from requirements.lock and install this project into it, editable.
# Python 3.11, 3.12 or 3.13: $PYTHON if set, else the newest of python3.13, python3.12, python3.11
# and python3 on PATH that runs and is in that range (an existing .venv in range is kept unless
# PYTHON names another version). Idempotent: does nothing when requirements.lock, pyproject.toml
# and the venv's Python have not changed since the last run.
set -euo pipefail
cd "$(dirname "$0")/.."

supported="3.11, 3.12 or 3.13"
in_range='import sys; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 13))'
version() { "$1" -c 'import platform; print(platform.python_version())' 2>/dev/null; }
need() {
  echo "ev-energy needs Python $supported (found: $1); set PYTHON=/path/to/python3.12 (or 3.11, 3.13)" >&2
  exit 1
}

if [ -n "${PYTHON:-}" ]; then
  found="$(version "$PYTHON")" || need "PYTHON=$PYTHON, which does not run"
  "$PYTHON" -c "$in_range" || need "PYTHON=$PYTHON, Python $found"
fi

# An existing .venv is replaced when it does not run, is out of range, or PYTHON asks for another X.Y.
if [ -e .venv ]; then
  have="$(version .venv/bin/python)" || have=""
  if [ -z "$have" ] || ! .venv/bin/python -c "$in_range" \
    || { [ -n "${PYTHON:-}" ] && [ "${have%.*}" != "${found%.*}" ]; }; then
    rm -rf .venv
  fi
fi

if [ ! -e .venv ]; then
  if [ -z "${PYTHON:-}" ]; then
    first=""
    for candidate in python3.13 python3.12 python3.11 python3; do
      path="$(command -v "$candidate")" || continue
      found="$(version "$path")" || continue # e.g. a pyenv shim of a version that is not selected
      if "$path" -c "$in_range"; then PYTHON="$path" && break; fi
      first="${first:-$path, Python $found}"
    done
    [ -n "${PYTHON:-}" ] || need "${first:-no python3 on PATH}"
  fi
  "$PYTHON" -m venv .venv
fi

stamp=.venv/.ev-energy-lock
want="$({ sha256sum requirements.lock pyproject.toml && version .venv/bin/python; } | sha256sum | cut -d' ' -f1)"
[ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || exit 0

# pip --quiet prints only warnings and errors (on stderr, in full), but for one harmless line per
# package: when a pip configuration lists a local file:// index (extra-index-url) that holds only some
# projects, pip warns "Location 'file:///.../<name>/' is ignored" for every other one. The configured
# indexes are still used as they are.
pip_quiet() {
  { .venv/bin/python -m pip --quiet --disable-pip-version-check "$@" 2>&1 1>&3 3>&- \
    | { grep -v -E "^WARNING: Location 'file://[^']*' is ignored" || true; } 1>&2; } 3>&1
}

echo "Setting up .venv with Python $(version .venv/bin/python) ..."
pip_quiet install --require-hashes --no-deps -r requirements.lock
pip_quiet install --no-deps --no-build-isolation -e .
echo "$want" >"$stamp"
echo "done: .venv is ready (.venv/bin/ev-energy --help)"
