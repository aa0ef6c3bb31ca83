"""Benchmark: the model stage or the report stage alone on a copy of a finished HOME, memory by phase.

Copies ``--home``'s warehouse (its lake is linked, read only) to ``--work`` and runs one stage in this
process, as the ``model_fits`` or ``report`` step runs it. A thread samples, every 50 ms, this
process's RSS, and every 200 ms the PSS of its whole tree (the fitting workers, the fork server);
each sample is booked to the phase running then (the stage's own functions, wrapped here to name
them). Prints each phase's peaks, the tree's split per process at its peak, and the wall time.
``--fresh`` empties the model tables first: a backfill's model stage, with no previous outputs.

    .venv/bin/python bench/bench_stage_memory.py --home /work/fleet365/home_20 --work /tmp/m20 --fresh
    .venv/bin/python bench/bench_stage_memory.py --home /work/fleet365/home_20 --work /tmp/m20 --stage report

Run it from a checkout (``PYTHONPATH`` another one to measure that code). Issue 16: the 20-vehicle fleet's
``ev-energy run`` peaks in its model step.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]
sys.path.append(str(REPO))  # after PYTHONPATH: another checkout there is the code measured

from bench.bench_backfill import tree_pss_kib  # noqa: E402

MODEL_TABLES = ("screening", "fits", "coefficients", "predictions", "accuracy")
# The functions whose time names the phase, per stage (module, names); a missing one is skipped.
PHASES = {
    "models": (
        (
            "pipelines.models.stage",
            ("read_table", "load_previous", "fit_all", "replace_table", "publish_files"),
        ),
        (
            "pipelines.models.api",
            ("_out_of_sample", "_concat", "accuracy_by_subset", "_reusable_cv", "_reuse"),
        ),
    ),
    "report": (
        ("pipelines.report.stage", ("read_table", "telemetry_sample", "report_pngs", "build_report")),
    ),
}


class PhaseSampler:
    """Peak RSS of this process and PSS of its tree, per named phase."""

    def __init__(self) -> None:
        self.phase = "imports"
        self.order: list[str] = []
        self.rss: dict[str, float] = {}
        self.tree: dict[str, float] = {}
        self.split: dict[str, list[int]] = {}
        threading.Thread(target=self._sample, daemon=True).start()

    def _sample(self) -> None:
        n = 0
        while True:
            phase = self.phase
            if phase not in self.order:
                self.order.append(phase)
            rss = int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
            self.rss[phase] = max(self.rss.get(phase, 0.0), rss)
            if n % 4 == 0:
                parts = [kib / 1024 for _, kib in tree_pss_kib(os.getpid()).values()]
                if sum(parts) > self.tree.get(phase, 0.0):
                    self.tree[phase], self.split[phase] = sum(parts), sorted(map(round, parts), reverse=True)
            n += 1
            time.sleep(0.05)

    def wrap(self, module: ModuleType, name: str) -> None:
        """Book the time inside ``module.name`` to a phase of that name."""
        fn: Callable | None = getattr(module, name, None)
        if fn is None:
            return

        def named(*args: object, **kwargs: object) -> object:
            self.phase = name
            try:
                return fn(*args, **kwargs)
            finally:
                self.phase = f"after {name}"

        setattr(module, name, named)


def copy_home(source: Path, dest: Path) -> None:
    """``dest`` with copies of ``source``'s published and build warehouses and a link to its lake."""
    shutil.rmtree(dest, ignore_errors=True)
    (dest / ".build").mkdir(parents=True)
    shutil.copy2(source / "warehouse.duckdb", dest / "warehouse.duckdb")
    shutil.copy2(source / ".build" / "warehouse.duckdb", dest / ".build" / "warehouse.duckdb")
    (dest / "lake").symlink_to((source / "lake").resolve())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--home", type=Path, required=True, help="a finished HOME (read only)")
    ap.add_argument("--work", type=Path, required=True, help="where the copy goes (replaced)")
    ap.add_argument("--stage", choices=sorted(PHASES), default="models")
    ap.add_argument("--fresh", action="store_true", help="models: no previous outputs (a backfill)")
    args = ap.parse_args()
    copy_home(args.home, args.work)
    sampler = PhaseSampler()
    import importlib

    import duckdb

    if args.fresh:
        with duckdb.connect(str(args.work / ".build" / "warehouse.duckdb")) as con:
            for table in MODEL_TABLES:
                con.execute(f'DELETE FROM "{table}"')
    for module, names in PHASES[args.stage]:
        for name in names:
            sampler.wrap(importlib.import_module(module), name)
    started = time.perf_counter()
    if args.stage == "models":
        from pipelines.models.stage import run_models_stage
        from pipelines.settings import expectations_dir

        log = logging.getLogger("bench_stage_memory")
        run_models_stage(
            args.work, expectations_dir() / "screening_decisions.toml", "bench", "bench", log, {}
        )
    else:
        from pipelines.report.stage import build_model_report

        build_model_report(args.work, {})
    wall = time.perf_counter() - started
    time.sleep(0.3)  # a last sample of the end
    print(f"{'phase':32}{'RSS MiB':>9}{'tree PSS MiB':>14}  tree at its peak, per process")
    for phase in sampler.order:
        split = sampler.split.get(phase, [])
        print(f"{phase:32}{sampler.rss[phase]:>9.0f}{sampler.tree.get(phase, 0):>14.0f}  {split[:5]}")
    print(f"{args.stage} stage: {wall:.1f} s; peak RSS {max(sampler.rss.values()):.0f} MiB, "
          f"tree PSS {max(sampler.tree.values()):.0f} MiB")  # fmt: skip


if __name__ == "__main__":
    main()
