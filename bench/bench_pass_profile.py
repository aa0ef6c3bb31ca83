"""Benchmark: where one warehouse pass spends its time and DuckDB memory, statement by statement.

A pass (one vehicle, ``--batch-days`` days: what a warehouse worker computes,
``pipelines.warehouse.parts.compute_pass``) is staged on a fresh in-memory DuckDB of one thread with
DuckDB's own profiler on. Prints, for every statement the pass executes (``sql/telemetry_steps.sql``,
``sql/trips.sql``, ``sql/segments.sql`` and the rest), its seconds, DuckDB's peak buffer memory and the
statement's first words, then the pass's totals. The peak is DuckDB's buffer manager, not the process:
what ``EV_ENERGY_DUCKDB_MEMORY`` must hold for the pass not to spill.

    .venv/bin/python bench/bench_pass_profile.py --lake-home H              # the first vehicle's 2nd pass
    .venv/bin/python bench/bench_pass_profile.py --lake-home H --passes 0 5 --batch-days 8
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


class ProfiledConnection:
    """A DuckDB connection whose ``execute`` records each statement's seconds and peak buffer memory."""

    def __init__(self, con: Any, profile: Path) -> None:
        self._con, self._profile = con, profile
        self.rows: list[tuple[float, float, str]] = []
        self.operators: list[tuple[float, str, str]] = []  # (seconds, operator, statement's first words)

    def execute(self, sql: str, *args: Any) -> Any:
        self._profile.unlink(missing_ok=True)  # a statement DuckDB does not profile leaves none
        started = time.perf_counter()
        result = self._con.execute(sql, *args)
        seconds = time.perf_counter() - started
        d = json.loads(self._profile.read_text()) if self._profile.exists() else {}
        peak = d.get("system", {}).get("peak_buffer_memory", 0) / 2**20
        self.rows.append((seconds, peak, " ".join(sql.split())))
        todo = list(d.get("operator", []))
        while todo:
            op = todo.pop()
            todo += op.get("children", [])
            info = op.get("extra_info", {})
            what = "; ".join(f"{k}: {v}" for k, v in info.items() if k != "Estimated Cardinality")
            self.operators.append((op.get("timing", 0.0), f"{op.get('type')} {what}", self.rows[-1][2][:40]))
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self._con, name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--lake-home", type=Path, required=True, help="a HOME whose lake is built (read only)")
    ap.add_argument("--vehicle", help="default: the lake's first")
    ap.add_argument("--passes", type=int, nargs="+", default=[1], help="indexes of the vehicle's passes")
    ap.add_argument("--batch-days", type=int, help="days per pass (default: the warehouse's)")
    ap.add_argument("--timezone", default="Europe/Brussels")
    ap.add_argument("--operators", type=int, default=8, help="how many of the slowest operators to print")
    args = ap.parse_args()

    import duckdb

    from pipelines.ingest.lake import lake_vehicle_days
    from pipelines.objectstore import register
    from pipelines.warehouse.build import BATCH_DAYS, stage_pass
    from pipelines.warehouse.parts import plan_passes
    from pipelines.warehouse.runner import install_macros
    from pipelines.warehouse.store import ensure_schema

    lake = args.lake_home.resolve() / "lake"
    days = lake_vehicle_days(lake)
    vehicle = args.vehicle or sorted(days)[0]
    plan = plan_passes({vehicle: days[vehicle]}, {vehicle: args.timezone}, args.batch_days or BATCH_DAYS)
    for index in args.passes:
        p = plan[index]
        with tempfile.TemporaryDirectory() as tmp:
            profile = Path(tmp) / "profile.json"
            raw = duckdb.connect(":memory:", config={"threads": 1})
            ensure_schema(raw)
            install_macros(raw)
            register(raw, lake)
            raw.execute("SET enable_profiling = 'json'")
            raw.execute("SET profiling_output = $path", {"path": str(profile)})
            con = ProfiledConnection(raw, profile)
            started = time.perf_counter()
            stage_pass(con, lake, p.vehicle_id, list(p.days), p.timezone)  # type: ignore[arg-type]
            wall = time.perf_counter() - started
            raw.close()
        print(f"== pass {index}: {vehicle} {p.days[0]}..{p.days[-1]} ({len(p.days)} days)")
        print(f"{'s':>7}{'peak MiB':>10}  statement")
        for seconds, peak, sql in con.rows:
            if seconds >= 0.01:
                print(f"{seconds:>7.2f}{peak:>10.1f}  {sql[:100]}")
        print(
            f"{wall:>7.2f}{max(r[1] for r in con.rows):>10.1f}  the whole pass (peak: its largest statement's)"
        )
        print(f"the {args.operators} slowest operators (DuckDB's timing):")
        for seconds, op, sql in sorted(con.operators, reverse=True)[: args.operators]:
            print(f"{seconds:>7.2f}  {op[:110]}  [{sql}]")


if __name__ == "__main__":
    main()
