"""Net elevation of each altitude source against the simulator's truth, and what it does to the model.

    .venv/bin/python bench/elevation_check.py --home data/home --truth data/truth [--models]

On a finished run over simulated data (one vehicle, the simulator's seed 0 terrain): every pipeline
trip that overlaps exactly one true trip (and that true trip no other) is scored against the true
net elevation (its climb − descent). Printed side by side, RMSE, median and 95th percentile of the
error: the end positions on the true terrain (the floor), the smoothed track, a DEM of the terrain
with a public DEM's error (``pipelines/simulate/dem.py``: what ``ev-energy simulate --dem`` writes),
and the parking places (the rule of ``sql/trip_places.sql``) for cells of 75, 150 and 300 m, by the
fewer visits of a trip's two places. ``--models``: the extended model fitted with each source's net
elevation for every trip (``fit_all``, no k-fold), year-ahead and year-back MAPE / WAPE and net
slope. docs/models.md, "Altitude sources", has the figures of the two-year default.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import duckdb
import numpy as np
import pandas as pd

from pipelines.dem import Dem
from pipelines.simulate.dem import PIXEL_DEG, dem_grid
from pipelines.simulate.routes import elevation_m

VISIT_BINS = ((1, 5), (5, 10), (10, 30), (30, 100), (100, None))


def _epoch(x: pd.Series) -> np.ndarray:
    x = pd.to_datetime(x, utc=True)
    return (x - pd.Timestamp("1970-01-01", tz="UTC")).dt.total_seconds().to_numpy()


def matched(trips: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """``trips`` that overlap exactly one true trip, which overlaps no other, with ``true_net``."""
    ts, te = _epoch(trips["start_ts"]), _epoch(trips["end_ts"])
    order = np.argsort(_epoch(truth["start_ts"]))
    tr = truth.iloc[order].reset_index(drop=True)
    trs, tre = _epoch(tr["start_ts"]), _epoch(tr["end_ts"])
    pick = np.full(len(trips), -1)
    for i in range(len(trips)):
        lo = max(int(np.searchsorted(tre, ts[i], side="right")) - 3, 0)
        hit = [j for j in range(lo, min(lo + 8, len(tr))) if min(te[i], tre[j]) - max(ts[i], trs[j]) > 0]
        pick[i] = hit[0] if len(hit) == 1 else -1
    ok = pick >= 0
    counts = pd.Series(pick[ok]).value_counts()
    ok &= pd.Series(pick).map(counts).fillna(0).to_numpy() == 1
    out = trips[ok].copy()
    out["true_net"] = (tr["climb_m"] - tr["descent_m"]).to_numpy()[pick[ok]]
    return out.reset_index(drop=True)


def simulated_dem(trips: pd.DataFrame, seed: int = 0) -> Dem:
    """The simulator's DEM over the trips' ends, in memory (the same grid and error as the GeoTIFF)."""
    lat = np.r_[trips["start_lat"], trips["end_lat"]]
    lon = np.r_[trips["start_lon"], trips["end_lon"]]
    h, (north, west) = dem_grid(np.nanmin(lat), np.nanmax(lat), np.nanmin(lon), np.nanmax(lon), seed)
    return Dem(
        path=Path("simulated"),
        heights=h.astype(float),
        transform=(PIXEL_DEG, 0.0, west, 0.0, -PIXEL_DEG, north),
        crs_wkt="",
        geographic=True,
    )


def places(trips: pd.DataFrame, place_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Net elevation between the two parking places of each trip, and the fewer of their visits.

    The cell rule of sql/trip_places.sql, in pandas, so cell sizes can be compared on one warehouse.
    """
    sides = []
    for side in ("start", "end"):
        cols = ["trip_id", f"{side}_lat", f"{side}_lon", f"{side}_alt_m"]
        sides.append(trips[cols].set_axis(["trip_id", "lat", "lon", "alt"], axis=1).assign(side=side))
    v = pd.concat(sides)
    cy = np.floor(v["lat"] * 111320.0 / place_m)
    cx = np.floor(v["lon"] * 111320.0 * np.cos(np.radians((cy + 0.5) * place_m / 111320.0)) / place_m)
    v["cell"] = list(zip(cy, cx, strict=True))
    v = v.join(v.groupby("cell")["alt"].agg(["mean", "count"]), on="cell")
    s = v[v["side"] == "start"].set_index("trip_id").reindex(trips["trip_id"])
    e = v[v["side"] == "end"].set_index("trip_id").reindex(trips["trip_id"])
    return (e["mean"] - s["mean"]).to_numpy(), np.minimum(s["count"], e["count"]).to_numpy()


def stats(err: np.ndarray) -> str:
    err = err[np.isfinite(err)]
    if not len(err):
        return "n    0"
    return (
        f"n {len(err):4d}  RMSE {np.sqrt(np.mean(err**2)):5.2f}  median|e| {np.median(np.abs(err)):5.2f}"
        f"  p95|e| {np.quantile(np.abs(err), 0.95):5.2f} m"
    )


def model_scores(trips: pd.DataFrame, net: np.ndarray) -> str:
    from pipelines.models import fit_all
    from pipelines.models.physics import physics_checks

    out = fit_all(
        trips.assign(net_elevation_m=net),
        None,
        None,
        run_id="elevation_check",
        code_version="elevation_check",
        models=("extended",),
        vehicles=False,
        kfolds=0,
    )
    a = out.accuracy[out.accuracy["subset"] == "all"].set_index("method")
    checks = physics_checks(out.coefficients, mass_kg=1700)
    slope = checks[(checks["check"] == "climb_efficiency") & checks["year"].isna()]["value"].iloc[0]
    return (
        f"year-ahead MAPE/WAPE {a.loc['year_ahead', 'mape_pct']:.2f}/{a.loc['year_ahead', 'wape_pct']:.2f} %"
        f"  year-back {a.loc['year_back', 'mape_pct']:.2f}/{a.loc['year_back', 'wape_pct']:.2f} %"
        f"  net slope {slope:.3f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--home", type=Path, required=True)
    parser.add_argument("--truth", type=Path, required=True)
    parser.add_argument("--models", action="store_true", help="also fit the extended model per source")
    args = parser.parse_args()

    with duckdb.connect(str(args.home / "warehouse.duckdb"), read_only=True) as con:
        all_trips = con.execute("SELECT * FROM trips").df()
    t = matched(all_trips, pd.read_parquet(args.truth / "trips.parquet"))
    dem = simulated_dem(t)
    dem_net = dem.sample(t["end_lat"], t["end_lon"]) - dem.sample(t["start_lat"], t["start_lon"])
    terrain = elevation_m(t["end_lat"].to_numpy(), t["end_lon"].to_numpy()) - elevation_m(
        t["start_lat"].to_numpy(), t["start_lon"].to_numpy()
    )
    track = (t["climb_m"] - t["descent_m"]).to_numpy()
    true = t["true_net"].to_numpy()
    print(f"trips matched one to one to a true trip: {len(t)} of {len(all_trips)}")
    print(f"{'end positions on the true terrain (floor)':44s}", stats(terrain - true))
    print(f"{'track (smoothed GPS climb - descent)':44s}", stats(track - true))
    print(f"{'DEM (1 arc-second, simulate --dem error)':44s}", stats(dem_net - true))
    print(f"{'as built (elevation_source ' + '/'.join(sorted(t['elevation_source'].unique())) + ')':44s}",
          stats(t["net_elevation_m"].to_numpy() - true))  # fmt: skip
    for place_m in (75, 150, 300):
        net, visits = places(t, place_m)
        print(f"{f'places {place_m} m, >= 5 visits':44s}", stats(np.where(visits >= 5, net, np.nan) - true))
        for lo, hi in VISIT_BINS:
            m = (visits >= lo) & ((visits < hi) if hi else True)
            if m.sum():
                label = f"   fewer visits in [{lo}, {hi or 'inf'})"
                print(f"{label:28s} places {stats((net - true)[m])} | DEM {stats((dem_net - true)[m])}")
    if args.models:
        print("\nExtended model, every trip's net elevation from one source (fit_all, kfolds 0)")
        print(f"{'as built':22s}", model_scores(all_trips, all_trips["net_elevation_m"].to_numpy()))
        full_dem = simulated_dem(all_trips)
        d = full_dem.sample(all_trips["end_lat"], all_trips["end_lon"]) - full_dem.sample(
            all_trips["start_lat"], all_trips["start_lon"]
        )
        print(f"{'DEM everywhere':22s}", model_scores(all_trips, d))
        print(f"{'track everywhere':22s}", model_scores(all_trips, (all_trips["climb_m"] - all_trips["descent_m"]).to_numpy()))  # fmt: skip
        for place_m in (75, 300):
            net, visits = places(all_trips, place_m)
            net = np.where(visits >= 5, net, (all_trips["climb_m"] - all_trips["descent_m"]).to_numpy())
            print(f"{f'places {place_m} m':22s}", model_scores(all_trips, net))


if __name__ == "__main__":
    main()
