"""The science stage: outlier screening, per-year fits, coefficient tables, predictions, the report."""

from collections.abc import Iterator

import dagster as dg

from assets.resources import Home, LandingZone
from assets.trips import WAREHOUSE_POOL, segments, trips
from pipelines import __version__, vehicles
from pipelines.models.names import (
    COEFFICIENTS_EXPECTATIONS,
    COEFFICIENTS_PHYSICS,
    COEFFICIENTS_TERM_SETS,
    MODEL_OUTPUTS,
    PREDICTIONS_EXPECTATIONS,
    CheckVerdict,
)
from pipelines.settings import expectations_dir

MODELS_GROUP = "models"

MODEL_CHECKS = [
    dg.AssetCheckSpec(
        COEFFICIENTS_EXPECTATIONS,
        asset="coefficients",
        description="GX suite expectations/coefficients.json: complete term sets, finite values, adjusted R² in [0, 1].",
    ),
    dg.AssetCheckSpec(
        COEFFICIENTS_TERM_SETS,
        asset="coefficients",
        description="Every fit lists exactly its model's terms (recounted from the rows).",
    ),
    dg.AssetCheckSpec(
        COEFFICIENTS_PHYSICS,
        asset="coefficients",
        description="Warning: signs (positive for distance, aero, aux, kinetic, climb; negative for descent), "
        "|B_descent| < B_climb, and the drivetrain efficiency implied by B_climb in a plausible range "
        "(each vehicle's mass from its vehicle.toml, else the paper's 1700 kg).",
    ),
    dg.AssetCheckSpec(
        PREDICTIONS_EXPECTATIONS,
        asset="predictions",
        description="GX suite expectations/predictions.json: finite predictions, intervals containing them.",
    ),
]


def _spec(key: str, deps: list, description: str) -> dg.AssetSpec:
    return dg.AssetSpec(key=key, deps=deps, description=description, kinds={"statsmodels", "duckdb"})


@dg.multi_asset(
    group_name=MODELS_GROUP,
    pool=WAREHOUSE_POOL,
    check_specs=MODEL_CHECKS,
    specs=[
        _spec(
            "screening",
            [trips, segments],
            "Every outlier candidate of every fit (|standardized residual| > 2 or Cook's distance > 1), "
            "the evidence found in its own data, the decision and its reason. Candidates are excluded only "
            "on evidence or an analyst's decision in expectations/screening_decisions.toml; nothing is deleted.",
        ),
        _spec(
            "fits",
            ["screening"],
            "One OLS fit per model (macro, hybrid, micro 2/5/10 min) × year (and all years) × vehicle (and "
            "fleet), after screening: n, adjusted R², coefficient covariance, residual variance and degrees "
            "of freedom, within-trip error correlation, input ranges, VIFs, robust SEs.",
        ),
        _spec(
            "coefficients",
            ["fits"],
            "The published coefficient tables, laid out like the paper's Tables 1 and 2: per model and year, "
            "n, adjusted R², and per term B, SE, standardized β, p-value and relative average contribution "
            "(%). Also under HOME/published/ as CSV, Parquet and Markdown.",
        ),
        _spec(
            "predictions",
            ["fits"],
            "Per trip and model: predicted energy, 99 % prediction interval, relative error (measured − "
            "predicted)/measured, and which fit the prediction comes from (in-sample, year-ahead, k-fold).",
        ),
    ],
)
def model_fits(
    context: dg.AssetExecutionContext, home: Home, landing: LandingZone
) -> Iterator[dg.MaterializeResult | dg.AssetCheckResult]:
    """Screen, fit and publish every model over the warehouse's trips and segments."""
    # The model code (scipy, statsmodels) and the report's (matplotlib) are imported by the steps that
    # run them: every process that loads these definitions (the UI's code server, the daemon, a run's
    # worker) imported them, 1.7 s of its start, for nothing.
    from pipelines.models.stage import run_models_stage

    summary = run_models_stage(
        home.layout.root,
        decisions_path=expectations_dir() / "screening_decisions.toml",
        run_id=context.run_id,
        code_version=__version__,
        log=context.log,
        masses=vehicles.masses(landing.path),
    )
    for key in MODEL_OUTPUTS:
        metadata = dict(summary.metadata.get(key, {}))
        if key == "coefficients":
            metadata["tables"] = dg.MetadataValue.md(summary.tables_markdown)
        yield dg.MaterializeResult(asset_key=key, metadata=metadata)
    for verdict in summary.checks:
        yield _check_result(verdict)


def _check_result(verdict: CheckVerdict) -> dg.AssetCheckResult:
    """A stage verdict as Dagster's check result (lists and dicts shown as JSON)."""
    return dg.AssetCheckResult(
        asset_key=verdict.asset,
        check_name=verdict.name,
        passed=verdict.passed,
        severity=dg.AssetCheckSeverity.ERROR if verdict.severity == "error" else dg.AssetCheckSeverity.WARN,
        metadata={
            k: dg.MetadataValue.json(v) if isinstance(v, list | dict) else v
            for k, v in verdict.metadata.items()
        },
    )


@dg.asset(
    group_name=MODELS_GROUP,
    deps=["coefficients", "predictions"],
    kinds={"html", "matplotlib"},
)
def report(home: Home, landing: LandingZone) -> dg.MaterializeResult:
    """The researchers' report, one self-contained HTML file (`HOME/published/report.html`): the
    coefficient tables beside the paper's Tables 1 and 2, prediction-interval width and relative error
    against trip energy, error histograms, the auxiliary and constant terms' share per trip, the
    regenerated share per trip, the four-quadrant acceleration vs battery-power plot and CMF
    histograms for trips and segments. The same figures are attached here as metadata.
    """
    from pipelines.report.stage import build_model_report  # why: as run_models_stage above

    path, figures = build_model_report(home.layout.root, vehicles.masses(landing.path))
    return dg.MaterializeResult(
        metadata={
            "path": dg.MetadataValue.path(str(path)),
            **{name: dg.MetadataValue.md(md) for name, md in figures.items()},
        }
    )
