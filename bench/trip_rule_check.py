"""The trip rule against the TUM files and the simulator's truth (issue 12); prints JSON.

    .venv/bin/python bench/trip_rule_check.py tum --home HOME [--data /work/shared/data/tum_i3]
    .venv/bin/python bench/trip_rule_check.py sim --home HOME --truth TRUTH

``tum``: HOME is an ``ev-energy run`` over a landing holding the TUM files (vehicle folder ``i3``,
``vehicle.toml`` ``format = "tum_i3"``, ``timezone = "Europe/Berlin"``). Per file: the trip(s) that
overlap it, their energy against ∫V·I over the whole file (trapezoid over the 10 Hz rows).

``sim``: HOME is an ``ev-energy run`` over ``ev-energy simulate``'s landing, TRUTH its truth. Trips
one-to-one (bench_trips.accuracy) and the 90th percentile of |energy error| by label, over all
matched trips and over those the screening keeps (no ``exclude`` for the macro model).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import duckdb

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_trips import accuracy, pair_with_truth

from pipelines.ingest.formats.tum import file_energy_kwh, tum_span


def tum(home: Path, data: Path) -> dict:
    con = duckdb.connect(str(home / "warehouse.duckdb"), read_only=True)
    try:
        trips = con.execute("SELECT epoch(start_ts), epoch(end_ts), energy_kwh FROM trips").fetchall()
    finally:
        con.close()
    rows = []
    for path in sorted(data.glob("Trip*.csv*")):
        file_kwh = file_energy_kwh(path)
        start_us, end_us = tum_span(path, data)
        hit = [e for s, en, e in trips if s <= end_us / 1e6 and en >= start_us / 1e6]
        kwh = sum(hit)
        rows.append(
            {
                "file": path.name,
                "trips": len(hit),
                "file_kwh": round(file_kwh, 4),
                "trip_kwh": round(kwh, 4),
                "err_pct": round(100 * (kwh / file_kwh - 1), 3) if file_kwh else None,
            }
        )
    errs = [abs(r["err_pct"]) for r in rows if r["err_pct"] is not None]
    return {
        "files": len(rows),
        "one_trip_per_file": sum(r["trips"] == 1 for r in rows),
        "within_0_5pct": sum(e <= 0.5 for e in errs),
        "over_1pct": sum(e > 1 for e in errs),
        "max_abs_err_pct": round(max(errs), 3) if errs else None,
        "per_file": rows,
    }


def sim(home: Path, truth: Path) -> dict:
    out = accuracy(home, truth)
    con = duckdb.connect(str(home / "warehouse.duckdb"), read_only=True)
    try:
        pair_with_truth(con, truth)
        kept = (
            "found_id NOT IN (SELECT trip_id FROM screening WHERE model = 'macro' AND decision = 'exclude')"
        )
        for name, where in (("all", "true"), ("screening_kept", kept)):
            for label in ("clean", "benign_fault", "should_reject", None):
                cond = f"{where} AND label = '{label}'" if label else where
                n, p90 = con.execute(
                    f"SELECT count(*), quantile_cont(abs(kwh_err), 0.9) FROM pairs WHERE {cond}"
                ).fetchone()
                out[f"p90_abs_energy_err_pct_{name}_{label or 'every'}"] = (
                    round(100 * p90, 3) if p90 is not None else None
                )
                out[f"n_{name}_{label or 'every'}"] = n
        out["unmatched_true"] = con.execute(
            "SELECT count(*) FROM truth WHERE trip_id NOT IN (SELECT true_id FROM pairs)"
        ).fetchone()[0]
        out["unmatched_found"] = con.execute(
            "SELECT count(*) FROM trips WHERE trip_id NOT IN (SELECT found_id FROM pairs)"
        ).fetchone()[0]
    finally:
        con.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("what", choices=["tum", "sim"])
    ap.add_argument("--home", type=Path, required=True)
    ap.add_argument("--truth", type=Path)
    ap.add_argument("--data", type=Path, default=Path("/work/shared/data/tum_i3"))
    a = ap.parse_args()
    print(json.dumps(tum(a.home, a.data) if a.what == "tum" else sim(a.home, a.truth), indent=1))


if __name__ == "__main__":
    main()
