#!/usr/bin/env bash
# Regenerate requirements.lock: one hashed, universal lock for CPython 3.11, 3.12 and 3.13 (the
# range in pyproject.toml). uv is a build tool, not a dependency of the project: it is installed
# into a throwaway venv under ${TMPDIR:-/tmp}. The versions already in the lock are kept unless a
# pin in pyproject.toml moved; extra arguments go to uv (e.g. --upgrade-package NAME).
set -euo pipefail
cd "$(dirname "$0")/.."

UV_VERSION=0.13.15
uvenv="${TMPDIR:-/tmp}/ev-energy-uv-$UV_VERSION"
if [ ! -x "$uvenv/bin/uv" ]; then
  python3 -m venv "$uvenv"
  "$uvenv/bin/python" -m pip install --quiet --disable-pip-version-check "uv==$UV_VERSION"
fi

"$uvenv/bin/uv" pip compile --quiet pyproject.toml requirements-build.in --extra dev \
  --universal --python-version 3.11 --generate-hashes -o requirements.lock "$@"

# uv writes a two-line header (its command); say what the lock is and how to remake it.
sed -i "2a\\
# Universal: one lock for CPython 3.11, 3.12 and 3.13 on every platform (environment markers pick the\\
# right entries). Regenerate with \`bash scripts/lock.sh\`: it installs uv $UV_VERSION (a build tool, not a\\
# dependency of the project) into a throwaway venv and runs the command above." requirements.lock
