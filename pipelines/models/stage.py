"""The model stage between the warehouse and the pure model code: read trips, fit, write, publish.

The one entry the ``model_fits`` asset calls. ``pipelines.models.fit_all`` does the science on DataFrames; this module moves the data: trips and
segments out of the build database, the outputs back in (one transaction), a published copy of the
warehouse, and the files under ``HOME/published/``. Fits whose inputs did not change are reused
from the previous outputs (their fingerprints match), so a new day of 2014 refits 2014 and all
years, not 2013.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import duckdb
import pandas as pd
from rich.console import Console

from pipelines.layout import HomeLayout
from pipelines.models.api import ModelOutputs, fit_all
from pipelines.models.checks import term_set_problems
from pipelines.models.names import (
    COEFFICIENTS_PHYSICS,
    COEFFICIENTS_TERM_SETS,
    EXPECTATIONS_CHECKS,
    OUTPUT_TABLES,
    CheckVerdict,
)
from pipelines.models.physics import physics_checks
from pipelines.models.tables import render_year
from pipelines.models.terms import segment_inputs
from pipelines.quality import ValidationOutcome, submit_validation
from pipelines.settings import model_workers
from pipelines.storage import atomic_path, atomic_write_text
from pipelines.warehouse import Warehouse, load_sql
from pipelines.warehouse.store import read_table, table_columns
from pipelines.workers import release_memory

# Fewer trips are fitted in this process: starting the pool (its fork server, then each worker
# importing statsmodels) costs more than two cores save. The 72-day daily run (240 trips, 12 tasks):
# fit_all 2.1 / 3.2 s in one process, 3.7 / 3.9 s with 2 workers, two fresh processes each.
POOL_MIN_TRIPS = 500


def stage_workers(trips: int) -> int:
    """Processes for the model and report stages over ``trips`` trips (:data:`POOL_MIN_TRIPS`)."""
    return model_workers() if trips >= POOL_MIN_TRIPS else 1


@dataclass
class StageSummary:
    """What one run of the model stage did: metadata per output asset, published files, check verdicts."""

    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    published: list[Path] = field(default_factory=list)
    checks: list[CheckVerdict] = field(default_factory=list)
    tables_markdown: str = ""


def load_previous(con: duckdb.DuckDBPyConnection, warehouse: Warehouse) -> ModelOutputs | None:
    """The outputs of the last run, for reuse of unchanged fits (None on the first run).

    Its predictions are not read here: ``fit_all`` asks for the rows it reuses
    (:func:`previous_predictions`, from a connection of its own), once it knows which fits are unchanged.
    """
    frames = {name: read_table(con, name) for name in OUTPUT_TABLES if name != "predictions"}
    if frames["fits"].empty or "fingerprint" not in frames["fits"]:
        return None
    return ModelOutputs(
        **frames,
        predictions=pd.DataFrame(),
        predictions_of=lambda keys, cv_models: previous_predictions(warehouse, keys, cv_models),
    )


def previous_predictions(warehouse: Warehouse, keys: list[tuple], cv_models: set[str]) -> pd.DataFrame:
    """The previous run's prediction rows a rerun reuses (``sql/previous_predictions.sql``): the
    in-sample rows of the fit ``keys`` (model, year, vehicle_id) and the cross-validations of
    ``cv_models``, in the order a read of the whole table gives them (``read_table``)."""
    if not keys and not cv_models:
        return pd.DataFrame()
    reused_keys = pd.DataFrame(
        {
            "model": pd.array([k[0] for k in keys], dtype="string"),
            "year": pd.array([k[1] for k in keys], dtype="Int64"),
            "vehicle_id": pd.array([k[2] for k in keys], dtype="string"),
        }
    )
    reused_cv = pd.DataFrame({"model": pd.array(sorted(cv_models), dtype="string")})
    with warehouse.connect() as con:
        con.register("_reused_keys", reused_keys)
        con.register("_reused_cv", reused_cv)
        return con.execute(load_sql("previous_predictions")).df()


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
    home: Path,
    decisions_path: Path,
    run_id: str,
    code_version: str,
    log: logging.Logger | Any,
    masses: Mapping[str, float],
) -> StageSummary:
    """Screen, fit and publish every model over HOME's warehouse; refit only what changed.

    ``masses``: each vehicle's mass in kg (``pipelines.vehicles.masses``), for the physics check.
    """
    warehouse = Warehouse(home)
    published_dir = HomeLayout(home).published_dir
    with warehouse.held():
        # Closed while fitting, so its buffer pool is not held through the fits; held() keeps the lock.
        with warehouse.connect() as con:
            trips = read_table(con, "trips")
            # Only what the models read: the time stamps and the other inputs are a third of the table.
            segments = read_table(con, "segments", columns=segment_inputs(table_columns(con, "segments")))
            previous = load_previous(con, warehouse)
        log.info(f"fitting on {len(trips)} trips and {len(segments)} segments")
        outputs = fit_all(
            trips,
            segments,
            decisions_path if decisions_path.exists() else None,
            run_id=run_id,
            code_version=code_version,
            previous=previous,
            workers=stage_workers(len(trips)),
        )
        del trips, segments, previous
        # The GX passes run in the validation process, when there is one, while this one writes.
        pending = submit_model_validations(outputs)
        with warehouse.connect() as con:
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
    summary.checks = model_checks(outputs, masses, pending)
    summary.tables_markdown = (published_dir / "coefficients.md").read_text()
    # glibc would keep the outputs' heap for this process's later steps (the report, other runs)
    del outputs, pending
    release_memory()
    return summary


def submit_model_validations(outputs: ModelOutputs) -> dict[str, Callable[[], ValidationOutcome | None]]:
    """The GX suites of coefficients and predictions, started (``pipelines.quality.submit_validation``);
    each gives None when its table has no rows."""
    frames = {asset: getattr(outputs, asset) for asset in EXPECTATIONS_CHECKS}
    return {asset: submit_validation(f, asset) if len(f) else lambda: None for asset, f in frames.items()}


def model_checks(
    outputs: ModelOutputs,
    masses: Mapping[str, float],
    pending: Mapping[str, Callable[[], ValidationOutcome | None]] | None = None,
) -> list[CheckVerdict]:
    """GX suites on coefficients and predictions, the term sets, and the physics of the coefficients.

    ``pending``: the suites already started (:func:`submit_model_validations`), else they run now.
    """
    pending = submit_model_validations(outputs) if pending is None else pending
    verdicts = []
    for asset, check in EXPECTATIONS_CHECKS.items():
        frame = getattr(outputs, asset)
        outcome = pending[asset]()
        verdicts.append(
            CheckVerdict(
                asset,
                check,
                outcome is None or outcome.success,
                "error",
                {"rows": len(frame), "report": outcome.report() if outcome else "no rows"},
            )
        )
    problems = term_set_problems(outputs.coefficients) if len(outputs.coefficients) else None
    verdicts.append(
        CheckVerdict(
            "coefficients",
            COEFFICIENTS_TERM_SETS,
            problems is None or problems.empty,
            "error",
            {"problems": [] if problems is None else problems.astype(str).to_dict("records")},
        )
    )
    physics = physics_checks(outputs.coefficients, mass_kg=masses) if len(outputs.coefficients) else None
    failed = physics[~physics["passed"]] if physics is not None and len(physics) else None
    shown = ["model", "year", "vehicle_id", "check", "value", "detail"]
    verdicts.append(
        CheckVerdict(
            "coefficients",
            COEFFICIENTS_PHYSICS,
            failed is None or failed.empty,
            "warn",
            {
                "checked": 0 if physics is None else len(physics),
                "failed": [] if failed is None else failed[shown].astype(str).to_dict("records"),
            },
        )
    )
    return verdicts


def publish_files(outputs: ModelOutputs, published_dir: Path) -> list[Path]:
    """Coefficient tables as CSV, Parquet and Markdown (paper layout), and the other outputs as Parquet."""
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


def _metadata(outputs: ModelOutputs) -> dict[str, dict[str, Any]]:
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


def print_coefficient_tables(warehouse_path: Path, console: Console) -> None:
    """The fleet tables per year and over all years from a published warehouse, as the paper's
    Tables 1 and 2 lay them out."""
    if not warehouse_path.exists():
        console.print(f"[yellow]no warehouse at {warehouse_path}[/yellow]")
        return
    with duckdb.connect(str(warehouse_path), read_only=True) as con:
        coefficients = read_table(con, "coefficients")
    if coefficients.empty:
        console.print("[yellow]no coefficients were published (too few trips?)[/yellow]")
        return
    fleet = coefficients[coefficients["vehicle_id"].isna()]
    years = sorted({int(y) for y in fleet["year"].dropna()})
    for year in [*years, None]:
        console.print(render_year(coefficients, year, fmt="text"))
