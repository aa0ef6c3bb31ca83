"""The ingest tests import the repo however pytest was started (the real data: ``tum_dir`` in tests/conftest.py)."""

from __future__ import annotations

import sys
from pathlib import Path

# The editable install may not map the package (its finder was built before the package had
# modules); make the repo importable regardless of how pytest was started.
_REPO = Path(__file__).resolve().parents[2]
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))
