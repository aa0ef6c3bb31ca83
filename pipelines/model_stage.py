"""The model stage between the warehouse and the pure model code: read trips, fit, write, publish.

``pipelines.models.fit_all`` does the science on DataFrames; this module moves the data: trips and
segments out of the build database, the outputs back in (one transaction), a published copy of the
warehouse, and the files under ``HOME/published/``. Fits whose inputs did not change are reused
from the previous outputs (their fingerprints match), so a new day of 2014 refits 2014 and all
years, not 2013.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import duckdb
import pandas as pd

from pipelines.storage import atomic_path, atomic_write_text

OUTPUT_TABLES = ("screening", "fits", "coefficients", "predictions", "accuracy")


@dataclass(frozen=True)
class CheckVerdict:
    """One asset check's outcome, independent of Dagster (the asset turns it into a check result)."""

    asset: str
    name: str
    passed: bool
    severity: str  # "error" or "warn"
    metadata: dict[str, Any]


@dataclass
class StageSummary:
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    published: list[Path] = field(default_factory=list)
    checks: list[CheckVerdict] = field(default_factory=list)
    tables_markdown: str = ""


def _table_exists(con: duckdb.DuckDBPyConnection, name: str) -> bool:
    return bool(
        con.execute(
            "SELECT count(*) FROM information_schema.tables WHERE table_schema = 'main' AND table_name = ?",
            [name],
        ).fetchone()[0]
    )


def _read(con: duckdb.DuckDBPyConnection, name: str) -> pd.DataFrame:
    return con.execute(f'SELECT * FROM "{name}"').df() if _table_exists(con, name) else pd.DataFrame()


def load_previous(con: duckdb.DuckDBPyConnection) -> Any:
    """The outputs of the last run, for reuse of unchanged fits (None on the first run)."""
    from pipelines.models import ModelOutputs

    frames = {name: _read(con, name) for name in OUTPUT_TABLES}
    if frames["fits"].empty or "fingerprint" not in frames["fits"]:
        return None
    return ModelOutputs(**frames)


def replace_table(con: duckdb.DuckDBPyConnection, name: str, frame: pd.DataFrame) -> None:
    """Replace a model output table's rows with ``frame``, matching columns by name.

    The table's shape (and its comments) come from ``sql/schema/model_tables.sql``; a column the model
    code adds without a schema change fails here, loudly, rather than silently reshaping the warehouse.
    """
    con.execute(f'DELETE FROM "{name}"')
    if frame.empty:
        return
    con.register("_frame", frame)
    try:
        con.execute(f'INSERT INTO "{name}" BY NAME SELECT * FROM _frame')
    finally:
        con.unregister("_frame")


def run_models_stage(
    warehouse: Any,
    published_dir: Path,
    state_dir: Path,
    decisions_path: Path,
    run_id: str,
    code_version: str,
    log: logging.Logger | Any,
    mass_kg: float | dict[str, float] = 1700.0,
) -> StageSummary:
    from pipelines.models import fit_all

    with warehouse.connect() as con:
        trips = _read(con, "trips")
        segments = _read(con, "segments")
        previous = load_previous(con)
        log.info(f"fitting on {len(trips)} trips and {len(segments)} segments")
        outputs = fit_all(
            trips,
            segments,
            decisions_path if decisions_path.exists() else None,
            run_id=run_id,
            code_version=code_version,
            previous=previous,
        )
        con.execute("BEGIN TRANSACTION")
        try:
            for name in OUTPUT_TABLES:
                replace_table(con, name, getattr(outputs, name))
            con.execute("COMMIT")
        except Exception:
            con.execute("ROLLBACK")
            raise
    warehouse.publish()
    summary = StageSummary()
    summary.published = publish_files(outputs, published_dir)
    summary.metadata = _metadata(outputs)
    summary.checks = model_checks(outputs, mass_kg)
    summary.tables_markdown = (published_dir / "coefficients.md").read_text()
    return summary


def model_checks(outputs: Any, mass_kg: float | dict[str, float]) -> list[CheckVerdict]:
    """GX suites on coefficients and predictions, the term sets, and the physics of the coefficients."""
    from pipelines.models.checks import term_set_problems
    from pipelines.models.physics import physics_checks
    from pipelines.quality import validate_frame

    verdicts = []
    for asset in ("coefficients", "predictions"):
        frame = getattr(outputs, asset)
        outcome = validate_frame(frame, asset) if len(frame) else None
        verdicts.append(
            CheckVerdict(
                asset,
                f"{asset}_expectations",
                outcome is None or outcome.success,
                "error",
                {"rows": len(frame), "report": outcome.report() if outcome else "no rows"},
            )
        )
    problems = term_set_problems(outputs.coefficients) if len(outputs.coefficients) else None
    verdicts.append(
        CheckVerdict(
            "coefficients",
            "coefficients_term_sets",
            problems is None or problems.empty,
            "error",
            {"problems": [] if problems is None else problems.astype(str).to_dict("records")},
        )
    )
    physics = physics_checks(outputs.coefficients, mass_kg=mass_kg) if len(outputs.coefficients) else None
    failed = physics[~physics["passed"]] if physics is not None and len(physics) else None
    shown = ["model", "year", "vehicle_id", "check", "value", "detail"]
    verdicts.append(
        CheckVerdict(
            "coefficients",
            "coefficients_physics",
            failed is None or failed.empty,
            "warn",
            {
                "checked": 0 if physics is None else len(physics),
                "failed": [] if failed is None else failed[shown].astype(str).to_dict("records"),
            },
        )
    )
    return verdicts


def publish_files(outputs: Any, published_dir: Path) -> list[Path]:
    """Coefficient tables as CSV, Parquet and Markdown (paper layout), and the other outputs as Parquet."""
    from pipelines.models.tables import render_year

    published_dir.mkdir(parents=True, exist_ok=True)
    written = []
    coefficients = outputs.coefficients
    with atomic_path(published_dir / "coefficients.csv") as tmp:
        coefficients.to_csv(tmp, index=False)
    written.append(published_dir / "coefficients.csv")
    for name in ("coefficients", "fits", "predictions", "screening", "accuracy"):
        frame = getattr(outputs, name)
        with atomic_path(published_dir / f"{name}.parquet") as tmp:
            frame.to_parquet(tmp, index=False)
        written.append(published_dir / f"{name}.parquet")
    fleet = coefficients[coefficients["vehicle_id"].isna()] if len(coefficients) else coefficients
    years = sorted({int(y) for y in fleet["year"].dropna()}) if len(fleet) else []
    parts = ["# Coefficient tables\n"]
    parts += [render_year(coefficients, year, fmt="markdown") for year in [*years, None]]
    written.append(atomic_write_text(published_dir / "coefficients.md", "\n".join(parts)))
    return written


def _metadata(outputs: Any) -> dict[str, dict[str, Any]]:
    fits = outputs.fits
    screening = outputs.screening
    excluded = int((screening["decision"] == "exclude").sum()) if len(screening) else 0
    return {
        "screening": {"candidates": len(screening), "exclusions": excluded},
        "fits": {
            "fits": len(fits),
            "reused_unchanged": len(outputs.reused),
            "estimable": int((fits["status"] != "not_estimable").sum()) if len(fits) else 0,
        },
        "coefficients": {"rows": len(outputs.coefficients)},
        "predictions": {"rows": len(outputs.predictions)},
    }


def build_model_report(
    warehouse_path: Path, published_dir: Path, sample_rows: int = 200_000
) -> tuple[Path, dict]:
    """The HTML report under ``published/report.html`` and the figures as Markdown for the UI.

    Reads the published warehouse read-only, like any analyst: the report shows what was published.
    """
    from pipelines.models import ModelOutputs
    from pipelines.report import build_report, figures_markdown, report_pngs

    with duckdb.connect(str(warehouse_path), read_only=True) as con:
        frames = {name: _read(con, name) for name in OUTPUT_TABLES}
        trips = _read(con, "trips")
        segments = _read(con, "segments")
        telemetry = _telemetry_sample(con, sample_rows)
    outputs = ModelOutputs(**frames)
    pngs = report_pngs(outputs, trips, segments, telemetry)
    html = build_report(outputs, trips, segments, telemetry=telemetry, pngs=pngs)
    target = atomic_write_text(published_dir / "report.html", html)
    return target, figures_markdown(outputs, trips, segments, telemetry, pngs=pngs)


def _telemetry_sample(con: duckdb.DuckDBPyConnection, rows: int) -> pd.DataFrame | None:
    """1 Hz rows for the four-quadrant plot: a fixed-seed sample, so reruns draw the same figure."""
    try:
        return con.execute(
            f"SELECT accel_mps2, battery_power_kw, speed_kmh FROM telemetry "
            f"WHERE accel_mps2 IS NOT NULL AND battery_power_kw IS NOT NULL "
            f"USING SAMPLE reservoir({int(rows)} ROWS) REPEATABLE (7)"
        ).df()
    except duckdb.Error:
        return None
