"""The model report: paper-layout tables and figures, as self-contained HTML and Dagster metadata.

The names below load on first use (PEP 562), so that importing a light module of this package does
not import matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pipelines.report.html import build_report, figures_markdown, report_figures, report_pngs

__all__ = ["build_report", "figures_markdown", "report_figures", "report_pngs"]


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.html"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
