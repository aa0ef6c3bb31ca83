"""The science stage: outlier screening, per-year fits, coefficient tables, predictions, the report."""

import dagster as dg

from assets.trips import WAREHOUSE_POOL, segments, trips
from pipelines import __version__
from pipelines.resources import Lake, WarehouseResource
from pipelines.settings import expectations_dir

MODELS_GROUP = "models"


@dg.multi_asset(
    group_name=MODELS_GROUP,
    pool=WAREHOUSE_POOL,
    specs=[
        dg.AssetSpec(
            kinds={"statsmodels", "duckdb"},
            key="screening",
            deps=[trips, segments],
            description="Every outlier candidate of every fit (|standardized residual| > 2 or Cook's "
            "distance > 1), the evidence found in its own data, the decision and its reason. Candidates "
            "are excluded only on evidence or an analyst's decision in expectations/screening_decisions.toml; "
            "nothing is deleted.",
        ),
        dg.AssetSpec(
            kinds={"statsmodels", "duckdb"},
            key="fits",
            deps=["screening"],
            description="One OLS fit per model (macro, hybrid, micro 2/5/10 min) × year (and all years) × "
            "vehicle (and fleet), after screening: n, adjusted R², coefficient covariance, residual "
            "variance and degrees of freedom, within-trip error correlation, input ranges, VIFs, robust SEs.",
        ),
        dg.AssetSpec(
            kinds={"statsmodels", "duckdb"},
            key="coefficients",
            deps=["fits"],
            description="The published coefficient tables, laid out like the paper's Tables 1 and 2: per "
            "model and year, n, adjusted R², and per term B, SE, standardized β, p-value and relative "
            "average contribution (%). Also under HOME/published/ as CSV, Parquet and Markdown.",
        ),
        dg.AssetSpec(
            kinds={"statsmodels", "duckdb"},
            key="predictions",
            deps=["fits"],
            description="Per trip and model: predicted energy, 99 % prediction interval, relative error "
            "(measured − predicted)/measured, and which fit the prediction comes from (in-sample, "
            "year-ahead, k-fold).",
        ),
    ],
)
def model_fits(context: dg.AssetExecutionContext, warehouse: WarehouseResource, lake: Lake):
    """Screen, fit and publish every model over the warehouse's trips and segments."""
    from pipelines.model_stage import run_models_stage

    summary = run_models_stage(
        warehouse=warehouse.get(),
        published_dir=warehouse.published_dir,
        state_dir=lake.state_dir,
        decisions_path=expectations_dir() / "screening_decisions.toml",
        run_id=context.run_id,
        code_version=__version__,
        log=context.log,
    )
    for key in ("screening", "fits", "coefficients", "predictions"):
        yield dg.MaterializeResult(asset_key=key, metadata=summary.metadata.get(key, {}))


MODEL_ASSETS = [model_fits]
