"""What issue 6 must show on a finished run over simulated data, printed from the warehouse and the truth.

    .venv/bin/python bench/models_check.py --home data/home --truth data/truth

Prints: fit status per model and year (fleet), hybrid vs macro adjusted R², the physics checks, the
extended model's terms not kept, every 99 % coverage cell (model × method × trip-energy bin) with its
trip count, issue 13's targets with this run's figures, the
screening's exclusions against the simulator's labels (a true trip counts as excluded when any
pipeline trip overlapping it was excluded from the all-years fleet fit of the model), and the
out-of-sample accuracy table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import duckdb
import pandas as pd


def excluded_share(con: duckdb.DuckDBPyConnection, truth: pd.DataFrame, model: str) -> pd.DataFrame:
    trips = con.execute("SELECT trip_id, start_ts, end_ts FROM trips").df()
    excluded = set(
        con.execute(
            "SELECT DISTINCT trip_id FROM screening WHERE decision = 'exclude' AND model = ? "
            "AND year IS NULL AND vehicle_id IS NULL",
            [model],
        ).df()["trip_id"]
    )
    trips["excluded"] = trips["trip_id"].isin(excluded)
    pairs = truth.merge(trips, how="cross", suffixes=("_true", ""))
    overlap = (pairs["start_ts"] < pairs["end_ts_true"]) & (pairs["end_ts"] > pairs["start_ts_true"])
    per_true = pairs[overlap].groupby(["trip_id_true", "label"])["excluded"].any().reset_index()
    out = per_true.groupby("label")["excluded"].agg(["count", "sum"])
    out["share_excluded"] = out["sum"] / out["count"]
    return out.rename(columns={"count": "true_trips", "sum": "excluded"})


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--truth", type=Path, required=True)
    args = parser.parse_args()

    from pipelines.models.physics import physics_checks

    pd.set_option("display.width", 160)
    truth = pd.read_parquet(args.truth / "trips.parquet")
    with duckdb.connect(str(args.home / "warehouse.duckdb"), read_only=True) as con:
        fits = con.execute(
            "SELECT model, year, status, n, n_trips, round(adj_r2, 4) AS adj_r2 FROM fits "
            "WHERE vehicle_id IS NULL ORDER BY model, year NULLS LAST"
        ).df()
        print("Fleet fits\n", fits.to_string(index=False), "\n")
        wide = fits.pivot_table(index="year", columns="model", values="adj_r2", dropna=False)
        print("hybrid adj R² above macro:", bool((fits.query("model == 'hybrid'")["adj_r2"].to_numpy()
              > fits.query("model == 'macro'")["adj_r2"].to_numpy()).all()), "\n", wide, "\n")  # fmt: skip
        coefficients = con.execute("SELECT * FROM coefficients WHERE vehicle_id IS NULL").df()
        checks = physics_checks(coefficients, mass_kg=1700)
        summary = checks.pivot_table(index=["model", "year"], columns="check", values="passed", dropna=False)
        print("Physics checks (True = passed)\n", summary.to_string(), "\n")
        for model in ("macro", "hybrid", "micro_2min"):
            print(
                f"Screening vs simulator labels, {model}, all-years fleet fit\n",
                excluded_share(con, truth, model),
                "\n",
            )
        acc = con.execute("SELECT * EXCLUDE (run_id, code_version, models_version) FROM accuracy").df()
        cols = ["model", "method", "n_test", "n", "mape_pct", "wape_pct", "rmse_kwh", "bias_pct"]
        cols += ["coverage_90", "coverage_95", "coverage_99"]
        overall = acc[acc["subset"] == "all"].sort_values(["method", "model"])
        print("Accuracy, all trips\n", overall[cols].round(4).to_string(index=False), "\n")
        bins = acc[acc["subset"].str.startswith("energy")]
        cells = bins.pivot_table(index=["method", "subset"], columns="model", values="coverage_99")
        n_cells = bins.pivot_table(index=["method", "subset"], columns="model", values="n")
        print("99 % coverage, every trip-energy bin (target 0.97-1.0)\n", cells.round(3).to_string(), "\n")
        print("Trips scored per cell\n", n_cells.astype(int).to_string(), "\n")
        low = bins.pivot_table(index="model", columns="method", values="coverage_99", aggfunc="min")
        print("Lowest 99 % coverage over the trip-energy bins (target 0.97-1.0)\n", low.round(3), "\n")
        wape = bins.pivot_table(index=["method", "subset"], columns="model", values="wape_pct")
        print("WAPE % by trip-energy bin\n", wape.round(2).to_string(), "\n")
        net = checks[checks["check"] == "climb_efficiency"][["model", "year", "value", "passed"]]
        print("Net climb slope / (m·g/3.6e6) (target 0.8-1.3)\n", net.round(3).to_string(index=False), "\n")
        dropped = con.execute(
            "SELECT year, dropped_terms, why FROM fits WHERE model = 'extended' AND vehicle_id IS NULL "
            "ORDER BY year NULLS LAST"
        ).df()
        print("Extended model: terms not kept per fleet fit\n", dropped.to_string(index=False), "\n")
        # Issue 13's targets, side by side with what this run gives.
        ya = overall.set_index(["model", "method"])["mape_pct"]
        ext_ya = float(ya.get(("extended", "year_ahead"), float("nan")))
        ext_net = net[(net["model"] == "extended") & net["year"].isna()]["value"]
        rows = [
            ("year-ahead MAPE extended <= 7.0 %", f"{ext_ya:.2f} %", ext_ya <= 7.0),
            (
                "99 % coverage in 0.97-1.0, every energy bin, model, method",
                f"lowest {low.min().min():.3f} ({low.stack().idxmin()})",
                bool(((low >= 0.97) & (low <= 1.0)).all().all()),
            ),
            (
                "net climb slope extended (all years) in 0.8-1.3",
                f"{float(ext_net.iloc[0]):.3f}" if len(ext_net) else "n/a",
                bool(len(ext_net) and 0.8 <= float(ext_net.iloc[0]) <= 1.3),
            ),
            (
                "year-ahead MAPE paper hybrid (for reference)",
                f"{float(ya.get(('hybrid', 'year_ahead'))):.2f} %",
                True,
            ),
        ]
        print("Issue 13 targets")
        for what, value, ok in rows:
            print(f"  {'PASS' if ok else 'FAIL'}  {what}: {value}")


if __name__ == "__main__":
    main()
