"""The report stage: the researchers' HTML report and its figures, from the published warehouse.

The one entry the ``report`` asset calls. It reads the published copy read-only, like any analyst, so
the report shows what was published.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import duckdb
import pandas as pd

from pipelines.layout import HomeLayout
from pipelines.models.api import ModelOutputs
from pipelines.models.stage import OUTPUT_TABLES, stage_workers
from pipelines.objectstore import register
from pipelines.quality import quarantine
from pipelines.report.html import build_report, figures_markdown, report_pngs
from pipelines.storage import atomic_write_text
from pipelines.warehouse import load_sql
from pipelines.warehouse.store import read_table

SAMPLE_ROWS = 200_000
# The rows and columns of a table the report reads, where not all: what pipelines.report.figures and
# .html select from them. Predictions: the fleet fits', in-sample of the all-years fit only (the
# figures show each trip once); screening: the decision counts. Read whole, the 20-vehicle fleet's
# screening (its evidence JSON) and predictions held 500 MiB of the run's process in this step.
REPORT_ROWS = {"predictions": "vehicle_id IS NULL AND (method <> 'in_sample' OR year IS NULL)"}
REPORT_COLUMNS = {
    "predictions": (
        *("model", "year", "vehicle_id", "method", "excluded", "level", "df"),
        *("predicted", "se_mean", "se_pred", "measured_kwh", "rel_error"),
    ),
    "screening": ("model", "vehicle_id", "decision"),
    "segments": ("segment_minutes", "cmf"),
}


def build_model_report(
    home: Path, masses: Mapping[str, float], sample_rows: int = SAMPLE_ROWS
) -> tuple[Path, dict[str, str]]:
    """Write ``HOME/published/report.html``; return its path and the figures as Markdown for the UI.

    ``masses``: each vehicle's mass (``pipelines.vehicles.masses``), for the physics table.
    """
    layout = HomeLayout(home)
    with duckdb.connect(str(layout.warehouse), read_only=True) as con:
        register(con, layout.root)  # the telemetry view of an object-store lake reads s3://
        # The figures show the fleet fits' predictions only: the vehicles' are most of the table.
        outputs = ModelOutputs(
            **{
                name: read_table(con, name, REPORT_ROWS.get(name), REPORT_COLUMNS.get(name))
                for name in OUTPUT_TABLES
            }
        )
        trips = read_table(con, "trips")
        segments = read_table(con, "segments", columns=REPORT_COLUMNS["segments"])
        telemetry = telemetry_sample(con, sample_rows)
    quarantined = quarantine.load(layout.lake.root).to_pandas()
    # A worker draws some figures meanwhile when the fits had workers (a small history has none).
    pngs = report_pngs(outputs, trips, segments, telemetry, workers=stage_workers(len(trips)))
    html = build_report(
        outputs, trips, segments, telemetry=telemetry, mass_kg=masses, pngs=pngs, quarantined=quarantined
    )
    target = atomic_write_text(layout.published_dir / "report.html", html)
    return target, figures_markdown(outputs, trips, segments, telemetry, pngs=pngs)


def telemetry_sample(con: duckdb.DuckDBPyConnection, rows: int) -> pd.DataFrame | None:
    """About ``rows`` 1 Hz rows, the same ones on every rerun (``sql/report_telemetry_sample.sql``);
    None without telemetry.

    The share of the lake to keep is ``rows`` over the vehicle-days' row count (``vehicle_days``, the
    days the telemetry view shows), so the sample's size holds as the history grows.
    """
    try:
        (total,) = con.execute(load_sql("vehicle_days_rows")).fetchone()
        per_million = 1_000_000 if total <= rows else -(-int(rows) * 1_000_000 // int(total))
        return con.execute(load_sql("report_telemetry_sample"), {"per_million": per_million}).df()
    except duckdb.Error:
        return None
