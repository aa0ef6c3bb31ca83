"""The model report: paper-layout tables and figures, as self-contained HTML and Dagster metadata."""

from pipelines.report.html import (
    build_report,
    figures_markdown,
    report_figures,
    report_pngs,
)

__all__ = ["build_report", "figures_markdown", "report_figures", "report_pngs"]
