"""Check ``ev-energy predict`` against what the model stage published, on a finished run.

    .venv/bin/python bench/predict_check.py --home /tmp/demo/home [--trace-every 10]

Prints three things:

1. Reproduction: every ``in_sample`` and ``year_ahead`` row of ``predictions``, re-predicted with
   :mod:`pipelines.predict` from the published ``HOME/published/fits.parquet`` and each trip's own
   aggregates (macro: distance, duration, ambient, HVAC share, climb, descent only; hybrid: the trip row;
   micro: its segment rows). Max |difference| of predicted, se_pred, lower, upper.
2. Year ahead: the 2013 fleet fit predicting the screened 2014 trips (screening exclusions from the
   published ``screening``), scored with ``pipelines.models.validation.accuracy``, next to the
   ``accuracy`` table's ``year_ahead`` row.
3. Trace path: every N-th trip cut from the telemetry lake as a trace (time, speed, smoothed altitude,
   ambient, HVAC) → regressors by the warehouse SQL in memory → max |difference| from the ``trips`` /
   ``segments`` rows, and from the published predictions.

Reads the warehouse read-only; writes nothing.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

from pipelines.models.terms import MODELS, is_micro, key_mask
from pipelines.models.validation import accuracy
from pipelines.predict import load_fit, macro_trips, predict_trips, read_fits, trace_regressors

COMPARE = ("predicted", "se_pred", "lower", "upper")
TRIP_COLS = ("distance_km", "duration_h", "aero_macro", "aero", "aux", "kinetic", "kinetic_pos", "kinetic_neg",
             "climb_m", "descent_m", "mean_ambient_c", "hvac_share")  # fmt: skip
SEG_COLS = ("distance_km", "duration_h", "aero", "aux", "kinetic_pos", "kinetic_neg", "climb_m", "descent_m")


def _inputs(model: str, trips: pd.DataFrame) -> pd.DataFrame:
    """What a user would give: for macro only the six basic inputs (aero_macro and aux recomputed)."""
    if model != "macro":
        return trips
    return macro_trips(
        trips["distance_km"], trips["duration_h"], trips["mean_ambient_c"], trips["hvac_share"],
        trips["climb_m"], trips["descent_m"], trip_id=trips["trip_id"].to_numpy(), driving_h=trips["driving_h"],
    )  # fmt: skip


def _scope(trips: pd.DataFrame, year, vehicle) -> pd.DataFrame:
    t = trips if year is None else trips[trips["year"] == year]
    return t if vehicle is None else t[t["vehicle_id"] == vehicle]


def _diff(ours: pd.DataFrame, table: pd.DataFrame) -> float:
    m = table.merge(ours, on="trip_id", suffixes=("", "_ours"), how="left", validate="one_to_one")
    if m["predicted_ours"].isna().any():
        raise AssertionError(f"{int(m['predicted_ours'].isna().sum())} trips not re-predicted")
    return max(float(np.nanmax(np.abs(m[c] - m[f"{c}_ours"]))) for c in COMPARE)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--home", type=Path, default=Path("/tmp/demo/home"))
    ap.add_argument("--trace-every", type=int, default=10, help="trace-check every N-th trip (0 = none)")
    args = ap.parse_args()
    t0 = time.time()
    fits, source = read_fits(coefficients=args.home / "published" / "fits.parquet")
    print(f"fits from {source}: {len(fits)} rows")
    con = duckdb.connect(str(args.home / "warehouse.duckdb"), read_only=True)
    trips = con.execute("SELECT * FROM trips").df()
    trips["year"] = pd.to_datetime(trips["date"]).dt.year
    segments = con.execute("SELECT * FROM segments").df()
    preds = con.execute("SELECT * FROM predictions WHERE method IN ('in_sample', 'year_ahead')").df()
    screening = con.execute("SELECT * FROM screening WHERE decision = 'exclude'").df()
    acc = con.execute("SELECT * FROM accuracy WHERE method = 'year_ahead'").df()
    lake = con.execute("SELECT value FROM warehouse_info WHERE key = 'lake_root'").fetchone()[0]

    print(
        "\n1. reproduction of the predictions table (max |difference|, kWh, over predicted/se_pred/lower/upper)"
    )
    worst = 0.0
    for model in MODELS:
        rows = 0
        d_model = 0.0
        for fit in fits[key_mask(fits, "model", model) & (fits["status"] != "not_estimable")].itertuples():
            year = None if pd.isna(fit.year) else int(fit.year)
            vehicle = None if pd.isna(fit.vehicle_id) else str(fit.vehicle_id)
            f = load_fit(model, year, vehicle, fits=fits)
            sel = preds[key_mask(preds, "model", model) & key_mask(preds, "year", year)
                        & key_mask(preds, "vehicle_id", vehicle)]  # fmt: skip
            for _method, table in sel.groupby("method"):
                t = trips[trips["trip_id"].isin(table["trip_id"])]
                ours = predict_trips(f, _inputs(model, t), segments)
                d_model = max(d_model, _diff(ours, table))
                rows += len(table)
        worst = max(worst, d_model)
        print(f"  {model:<12} {rows:6d} rows  max |diff| {d_model:.3g}")
    print(f"  all models: max |diff| {worst:.3g}")

    print("\n2. year ahead: fleet fit of year y predicting the screened trips of y+1")
    years = sorted(int(y) for y in trips["year"].unique())
    cols = ["mape_pct", "bias_pct", "coverage_90", "coverage_95", "coverage_99"]
    print(f"  {'model':<12} {'n':>5}  " + "  ".join(f"{c:>11}" for c in cols) + "   (ours / accuracy table)")
    for model in MODELS:
        for y0, y1 in itertools.pairwise(years):
            f = load_fit(model, y0, None, fits=fits)
            excluded = screening[key_mask(screening, "model", model) & key_mask(screening, "year", y1)
                                 & key_mask(screening, "vehicle_id", None)]["trip_id"]  # fmt: skip
            test = trips[(trips["year"] == y1) & ~trips["trip_id"].isin(excluded)]
            ours = predict_trips(f, _inputs(model, test), segments)
            ours["measured_kwh"] = test.set_index("trip_id")["energy_kwh"].reindex(ours["trip_id"]).to_numpy()
            ours["rel_error"] = (ours["measured_kwh"] - ours["predicted"]) / ours["measured_kwh"]
            ours["df"] = f.df
            a = accuracy(ours.assign(model=model), ["model"]).iloc[0]
            ref = acc[acc["model"] == model].iloc[0]
            cells = "  ".join(f"{a[c]:5.3f}/{ref[c]:5.3f}" for c in cols)
            print(f"  {model:<12} {int(a['n']):5d}  {cells}   (table n={int(ref['n'])})")

    if args.trace_every:
        print(
            f"\n3. trace path on every {args.trace_every}-th trip (lake telemetry slices → warehouse SQL in memory)"
        )
        sample = trips.sort_values("start_ts").iloc[:: args.trace_every]
        con.execute(
            "CREATE TEMP TABLE tel AS SELECT vehicle_id, ts, speed_kmh, alt_smooth_m, ambient_c, hvac_on "
            "FROM read_parquet(?, hive_partitioning = true, union_by_name = true)",
            [f"{lake}/telemetry_1hz/*/*/*.parquet"],
        )
        d_trip = {c: 0.0 for c in TRIP_COLS}
        d_seg = {c: 0.0 for c in SEG_COLS}
        d_pred = {m: 0.0 for m in MODELS}
        fleet_all = {m: load_fit(m, None, None, fits=fits) for m in MODELS}
        in_sample = preds[
            (preds["method"] == "in_sample") & preds["year"].isna() & preds["vehicle_id"].isna()
        ]
        for t in sample.itertuples():
            trace = con.execute(
                "SELECT ts AS time, speed_kmh, alt_smooth_m, ambient_c, hvac_on FROM tel "
                "WHERE vehicle_id = ? AND ts BETWEEN ? AND ? ORDER BY ts",
                [t.vehicle_id, t.start_ts, t.end_ts],
            ).df()
            reg = trace_regressors(trace)
            ours, theirs = reg.trip.iloc[0], trips[trips["trip_id"] == t.trip_id].iloc[0]
            for c in TRIP_COLS:
                d_trip[c] = max(d_trip[c], abs(float(ours[c]) - float(theirs[c])))
            seg_theirs = segments[segments["trip_id"] == t.trip_id].sort_values(
                ["segment_minutes", "segment_index"]
            )
            if len(seg_theirs) != len(reg.segments):
                raise AssertionError(
                    f"{t.trip_id}: {len(reg.segments)} segments from the trace, {len(seg_theirs)} in segments"
                )
            for c in SEG_COLS:
                d_seg[c] = max(
                    d_seg[c], float(np.max(np.abs(reg.segments[c].to_numpy() - seg_theirs[c].to_numpy())))
                )
            trip_row = reg.trip.assign(trip_id=t.trip_id)
            seg_rows = reg.segments.assign(trip_id=t.trip_id)
            for m in MODELS:
                table = in_sample[(in_sample["model"] == m) & (in_sample["trip_id"] == t.trip_id)]
                if table.empty:
                    continue
                p = predict_trips(fleet_all[m], trip_row, seg_rows if is_micro(m) else None)
                d_pred[m] = max(
                    d_pred[m],
                    float(np.max(np.abs(p[list(COMPARE)].to_numpy() - table[list(COMPARE)].to_numpy()))),
                )
        print(f"  {len(sample)} trips; max |trace − trips| per column:")
        print("   " + ", ".join(f"{c} {v:.2g}" for c, v in d_trip.items()))
        print("  max |trace − segments| per column (all 2/5/10-min segments of those trips):")
        print("   " + ", ".join(f"{c} {v:.2g}" for c, v in d_seg.items()))
        print("  max |trace prediction − predictions table| (all-years fleet fit, kWh):")
        print("   " + ", ".join(f"{m} {v:.2g}" for m, v in d_pred.items()))
    print(f"\ndone in {time.time() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
