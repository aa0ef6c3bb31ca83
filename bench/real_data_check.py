"""Real and realistic logs through the telemetry stage: seconds flagged by reason, days quarantined,
lines read and driving distance reaching telemetry. Prints JSON.

    .venv/bin/python bench/real_data_check.py [--tum DIR] [--leafspy-days 30] [--only tum|leafspy]

Runs whatever ``pipelines`` is importable, so the same script measures another checkout's code:
``PYTHONPATH=/path/to/other/checkout .venv/bin/python bench/real_data_check.py`` (main's code has no
``quality_flags``: its flagged figures are zero). The Leaf Spy corpus comes from
``tests/ingest/leafgen.py`` (``leafspy_corpus``): reversing, a 95 degC ambient sentinel, a field-count
change mid-file, both date orders, 5-20 s gaps; its truth distance is the generator's.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import sys
import tempfile
from pathlib import Path

import polars as pl

from pipelines import settings
from pipelines.ingest import discover_days, read_vehicle_config
from pipelines.ingest.stage import ingest_vehicle_days

ROOT = Path(__file__).resolve().parents[1]

log = logging.getLogger("real_data_check")


def stage_figures(landing: Path, home: Path, vehicle_id: str) -> dict:
    """Run the telemetry stage over every day of one vehicle; what came out."""
    vehicle_dir = landing / vehicle_id
    days = sorted(discover_days(vehicle_dir, read_vehicle_config(vehicle_dir)))
    result = ingest_vehicle_days(landing, home, {vehicle_id: days}, None, log)
    reports = [
        report
        for p in sorted((home / "lake" / "ingest_reports").rglob("reports.json"))
        for _, report in sorted(json.loads(p.read_text()).items())
    ]
    by_reason: dict[str, float] = {}
    seconds = flagged = 0
    per_day = {}
    for r in reports:
        n = int(r.get("seconds_written") or 0)
        q = r.get("quality") or {}
        seconds += n
        flagged += int(q.get("seconds_flagged") or 0)
        for k, share in (q.get("by_reason") or {}).items():
            by_reason[k] = by_reason.get(k, 0) + round(share * n)
        per_day[r["date"]] = round(float(q.get("flagged_share") or 0.0), 5)
    parts = sorted((home / "lake" / "telemetry_1hz").rglob("*.parquet"))
    tel = pl.concat([pl.read_parquet(p) for p in parts], how="diagonal_relaxed") if parts else pl.DataFrame()
    quarantined_days = {k for k in result.quarantined}
    kept = (
        tel.filter(
            ~pl.concat_str([pl.col("vehicle_id"), pl.lit("|"), pl.col("ts").dt.date().cast(pl.String)]).is_in(
                list(quarantined_days)
            )
        )
        if tel.height
        else tel
    )
    null_share = {
        c: round(float(tel[c].is_null().mean()), 5)  # type: ignore[arg-type]
        for c in ("battery_power_kw", "speed_kmh")
        if tel.height
    }
    return {
        "days": len(days),
        "days_quarantined": len(result.quarantined),
        "quarantined": dict(sorted(result.quarantined.items())),
        "seconds": seconds,
        "seconds_flagged": flagged,
        "seconds_flagged_by_reason": dict(sorted(by_reason.items())),
        "flagged_share_worst_day": max(per_day.values(), default=0.0),
        "null_share": null_share,
        "distance_km_in_telemetry": round(float(tel["step_distance_km"].sum()) if tel.height else 0.0, 3),
        "distance_km_in_unquarantined_days": round(
            float(kept["step_distance_km"].sum()) if kept.height else 0.0, 3
        ),
        "energy_kwh_in_telemetry": round(float(tel["step_energy_kwh"].sum()) if tel.height else 0.0, 3),
        "lines_read": sum(int(r.get("frames_read") or 0) for r in reports),
    }


def tum(tum_dir: Path, work: Path) -> dict:
    trips = sorted(tum_dir.glob("Trip*.csv.gz"))
    if not trips:
        # Judged on nothing, the check would print 0 days and 0 quarantined: a pass it never earned.
        raise SystemExit(f"{tum_dir}: no TUM trip files (Trip*.csv.gz); give --tum")
    vd = work / "landing" / "i3"
    vd.mkdir(parents=True)
    for p in trips:
        (vd / p.name).symlink_to(p)
    (vd / "overview.csv").symlink_to(tum_dir / "overview.csv")
    (vd / "vehicle.toml").write_text('format = "tum_i3"\ntimezone = "Europe/Berlin"\nmodel = "BMW i3 60Ah"\n')
    return stage_figures(work / "landing", work / "home", "i3")


def leafspy(days: int, work: Path) -> dict:
    # this checkout's generator, by path: PYTHONPATH may point ``pipelines`` at another checkout
    spec = importlib.util.spec_from_file_location("leafgen", ROOT / "tests" / "ingest" / "leafgen.py")
    assert spec is not None and spec.loader is not None
    leafgen = importlib.util.module_from_spec(spec)
    sys.modules["leafgen"] = leafgen  # its dataclasses look their module up
    spec.loader.exec_module(leafgen)
    leafspy_corpus = leafgen.leafspy_corpus

    vd = work / "landing" / "leaf2013"
    truth = leafspy_corpus(vd, days=days)
    out = stage_figures(work / "landing", work / "home", "leaf2013")
    out["lines_in_files"] = truth["data_lines"]
    out["lines_read_share"] = round(out["lines_read"] / truth["data_lines"], 5)
    out["distance_km_logged"] = round(truth["distance_km"], 3)
    out["distance_share_in_unquarantined_days"] = round(
        out["distance_km_in_unquarantined_days"] / truth["distance_km"], 5
    )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    # Where the tests find it: the shared folder (EV_ENERGY_SHARED, else ../shared), else the subset
    # vendored in tests/data.
    ap.add_argument("--tum", type=Path, default=settings.real_data("tum_i3"))
    ap.add_argument("--leafspy-days", type=int, default=30)
    ap.add_argument("--only", choices=("tum", "leafspy"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    import pipelines

    out: dict = {"code": str(Path(pipelines.__file__).parents[1])}
    with tempfile.TemporaryDirectory() as tmp:
        if args.only in (None, "tum"):
            out["tum_i3"] = tum(args.tum, Path(tmp) / "tum")
        if args.only in (None, "leafspy"):
            out["leafspy"] = leafspy(args.leafspy_days, Path(tmp) / "leafspy")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
