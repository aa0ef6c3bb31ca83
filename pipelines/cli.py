"""The ``ev-energy`` command line: simulate a fleet, run the pipeline, predict a trip, query the warehouse.

Each command imports the code it runs inside its own function, on purpose: ``ev-energy --help`` and a
mistyped option answer at once instead of after loading polars, statsmodels and Dagster.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import json
import os
import sys
import threading
import warnings
from datetime import date
from pathlib import Path
from typing import NoReturn

EXAMPLES_SIMULATE = """\
examples:
  ev-energy simulate --out data/landing --truth data/truth
      the paper's vehicle: one 2012 Leaf, 2013-01-01 to 2014-12-31, logged at 1 Hz
  ev-energy simulate --out /tmp/fleet --truth /tmp/fleet-truth --vehicles 20 --start 2014-01-01 --end 2014-03-31
  ev-energy simulate --out /tmp/raw --truth /tmp/truth --start 2013-06-01 --end 2013-06-02 --rate full
"""

EXAMPLES_RUN = """\
examples:
  ev-energy run --landing data/landing --home data/home
      every stage for every vehicle-day found; then: duckdb data/home/warehouse.duckdb -readonly
  ev-energy run --landing data/landing --home data/home --vehicle leaf01 --start 2014-01-01 --end 2014-01-31
      backfill one vehicle over a date range (and refit)
"""

EXAMPLES_PREDICT = """\
examples:
  ev-energy predict --home data/home --model macro --year 2013 \\
      --distance-km 25 --duration-min 40 --ambient-c 5 --hvac-share 0.8 --climb-m 120 --descent-m 110
  ev-energy predict --coefficients data/home/published/fits.parquet --model hybrid --trace trip.csv --json
  ev-energy predict --home data/home --model micro_2min --trace trip.parquet --level 90 --level 95
  ev-energy predict --home data/home --model extended --trace trip.csv --park-h 9 --soc-start-pct 80
trace columns: time (ISO or seconds), speed_kmh, altitude_m (raw) or alt_smooth_m; optional ambient_c, hvac_on
"""

EXAMPLES_SQL = """\
examples:
  ev-energy sql --home data/home "SELECT model, year, adj_r2 FROM fits WHERE vehicle_id IS NULL"
  ev-energy sql --home data/home --csv "SELECT * FROM trips" > trips.csv
  ev-energy sql --home data/home "SHOW TABLES"
"""
SQL_MAX_ROWS = 100  # the table view; --csv prints every row


def _date(text: str) -> date:
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a date (YYYY-MM-DD): {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ev-energy",
        description="EV CAN logger dumps → 1 Hz telemetry → trips and segments → energy-consumption models "
        "(De Cauwer, Van Mierlo, Coosemans, Energies 2015).",
        epilog="Run `ev-energy <command> --help` for a command's options and examples.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="command")

    sim = sub.add_parser(
        "simulate",
        help="write simulated Leaf logger dumps (candump -L + NMEA) and their ground truth",
        description="Simulate logger dumps of 2012 Nissan Leafs around outer Brussels, with known truth.",
        epilog=EXAMPLES_SIMULATE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sim.add_argument("--out", type=Path, required=True, help="landing zone to write, LANDING/<vehicle_id>/")
    sim.add_argument(
        "--truth", type=Path, required=True, help="folder for the truth Parquet (not inside --out)"
    )
    sim.add_argument("--vehicles", type=int, default=1, help="number of vehicles (default 1)")
    sim.add_argument("--start", type=_date, default=date(2013, 1, 1), help="first day (default 2013-01-01)")
    sim.add_argument("--end", type=_date, default=date(2014, 12, 31), help="last day (default 2014-12-31)")
    sim.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives identical files")
    sim.add_argument(
        "--rate",
        choices=["1hz", "full"],
        default="1hz",
        help="1hz (like the paper's logger) or full bus rate",
    )
    sim.add_argument("--no-progress", action="store_true", help="no progress bar")
    sim.add_argument(
        "--dem",
        type=Path,
        help="also write a GeoTIFF DEM of the simulated terrain (1 arc-second, SRTM-like error) "
        "for EV_ENERGY_DEM",
    )

    run = sub.add_parser(
        "run",
        help="run every stage (through Dagster, in-process) over the landing zone",
        description="Register the vehicles under LANDING/<vehicle_id>/, materialize telemetry, trips and "
        "segments for every vehicle-day found, then screening, fits, coefficients, predictions and the "
        "report. Shows one progress bar per stage, then a summary (vehicles, days ok, days quarantined and "
        "why, inputs refused (folders, files, days), warnings by kind, the log file) and the coefficient tables. Runs are recorded "
        "in the Dagster instance the UI opens (DAGSTER_HOME, default HOME/.dagster). Exit status 0 when "
        "every stage ran (quarantined days included), 1 when a stage failed.",
        epilog=EXAMPLES_RUN,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("--landing", type=Path, required=True, help="the landing zone (read-only)")
    run.add_argument(
        "--home",
        type=_home,
        required=True,
        help="outputs: lake/, warehouse.duckdb, published/ (a folder, or s3://bucket/prefix: docs/deploy.md)",
    )
    run.add_argument("--vehicle", action="append", help="only this vehicle (repeatable)")
    run.add_argument("--start", type=_date, help="first day to (re)build (default: first day with data)")
    run.add_argument("--end", type=_date, help="last day to (re)build (default: last day with data)")
    run.add_argument(
        "--verbose",
        action="store_true",
        help="stream Dagster's log lines (level EV_ENERGY_LOG_LEVEL) instead of progress bars; "
        "either way the full log is in HOME/logs/<run>.log",
    )
    run.add_argument(
        "--full-tables",
        action="store_true",
        help="print the coefficient tables in the paper's layout (B, SE, β, P, contribution) instead of "
        "the compact B-only tables",
    )
    _add_predict_parser(sub)
    _add_sql_parser(sub)
    shard = sub.add_parser(
        "shard-of",
        help="a vehicle's shard, and the launchpad config that backfills it alone in the UI",
        description="Print a vehicle's partition shard (EV_ENERGY_SHARDS), the shard-day range of its "
        "backfill and the run config that limits the run to it: what `ev-energy run --vehicle V "
        "--start A --end B` launches, for the UI's launchpad.",
    )
    migrate = sub.add_parser(
        "migrate-lake",
        help="move a lake of one file per vehicle-day into shard-day objects (once, after upgrading)",
        description="Move HOME/lake/telemetry_1hz/vehicle=<id>/date=<D>/part-0.parquet and its ingest "
        "reports into one object per shard-day (telemetry_1hz/date=<D>/shard=<S>/part.parquet), then "
        "refresh and republish the warehouse's telemetry view. Idempotent: each object is written "
        "atomically before the old files of its shard-day are removed, so a rerun after a crash finishes "
        "the job. Stop the pipeline (sensor, schedule, runs) while it runs.",
    )
    migrate.add_argument("home", type=_home, help="the HOME of the lake (a folder, or s3://bucket/prefix)")
    shard.add_argument("vehicle", help="vehicle id (its landing folder)")
    shard.add_argument("--start", type=_date, help="first day of the backfill")
    shard.add_argument("--end", type=_date, help="last day of the backfill")
    return parser


def _year(text: str) -> int | None:
    if text.strip().lower() in ("all", ""):
        return None
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a year (e.g. 2013) or 'all': {text!r}") from None


def _add_predict_parser(sub: argparse._SubParsersAction) -> None:
    from pipelines.models.terms import MODELS  # late: see the module docstring

    pred = sub.add_parser(
        "predict",
        help="predict a planned trip's energy from the published coefficients",
        description="Predict a trip's energy (kWh, prediction interval, Wh/km, share of each term) from one "
        "published fit: the macro model from basic inputs, any model from a speed trace. Reads only the fit; "
        "writes nothing.",
        epilog=EXAMPLES_PREDICT,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    src = pred.add_mutually_exclusive_group(required=True)
    src.add_argument("--home", type=Path, help="HOME of a run: reads HOME/warehouse.duckdb (table fits)")
    src.add_argument(
        "--coefficients", type=Path, help="a published fits.parquet (HOME/published/fits.parquet)"
    )
    pred.add_argument("--model", required=True, choices=MODELS, help="which model's fit")
    pred.add_argument("--year", type=_year, default=None, help="fit year (default: all years)")
    pred.add_argument("--vehicle", default=None, help="vehicle's own fit (default: the fleet fit)")
    pred.add_argument("--trace", type=Path, help="trace file (CSV or Parquet): hybrid and micro need one")
    pred.add_argument("--distance-km", type=float, help="macro: trip distance, km")
    pred.add_argument("--duration-min", type=float, help="macro: driving time, min")
    pred.add_argument(
        "--idle-min",
        type=float,
        default=0.0,
        help="macro: car on, standing, before leaving and after arriving (climate), min (default 0)",
    )
    pred.add_argument("--ambient-c", type=float, help="ambient temperature, °C (a trace's ambient_c wins)")
    pred.add_argument(
        "--hvac-share", type=float, help="share of the time the climate is on, 0..1 (trace: 0 or 1)"
    )
    pred.add_argument("--climb-m", type=float, help="macro: total climb, m")
    pred.add_argument("--descent-m", type=float, help="macro: total descent, m (positive)")
    pred.add_argument(
        "--park-h", type=float, help="extended: hours the car stood before the trip (its warm-up)"
    )
    pred.add_argument(
        "--soc-start-pct", type=float, help="extended: state of charge at departure, %% (regen availability)"
    )
    pred.add_argument(
        "--net-elevation-m",
        type=float,
        help="extended: end minus start elevation, m (a map; default the trace's altitude)",
    )
    pred.add_argument(
        "--level",
        type=float,
        action="append",
        help="another interval level, 0.9 or 90 (repeatable; 99 %% always)",
    )
    pred.add_argument("--json", action="store_true", help="print JSON instead of text")


def _add_sql_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser(
        "sql",
        help="run one SQL query on the published warehouse, read-only",
        description="Run one SQL query on HOME/warehouse.duckdb, opened read-only (the pipeline's file is "
        f"never touched), and print the result as a table (first {SQL_MAX_ROWS} rows) or as CSV.",
        epilog=EXAMPLES_SQL,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    q.add_argument("query", help='the query, e.g. "SELECT * FROM fits"')
    q.add_argument("--home", type=Path, help="HOME of a run (default: EV_ENERGY_HOME, else data/home)")
    q.add_argument("--csv", action="store_true", help="print every row as CSV instead of a table")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # Dagster flags its beta APIs on every import; they are pinned and tested here, so say it once, in docs.
    warnings.filterwarnings("ignore", message=".*is currently in (beta|preview)")
    try:
        if args.command == "simulate":
            return _simulate(args)
        if args.command == "run":
            code = _run(args)
            if argv is None:  # the command itself, not a caller that goes on (a test, a script)
                exit_without_teardown(code)
            return code
        if args.command == "predict":
            return _predict(args)
        if args.command == "sql":
            return _sql(args)
        if args.command == "migrate-lake":
            return _migrate_lake(args)
        if args.command == "shard-of":
            from pipelines.backfill import launchpad_text  # late: see the module docstring

            print(launchpad_text(args.vehicle, args.start, args.end))
            return 0
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:  # bad arguments or paths: a message, not a traceback
        print(f"ev-energy {args.command}: {exc}", file=sys.stderr)
        return 2
    return 2


def exit_without_teardown(code: int) -> NoReturn:
    """End this process with ``code`` as the interpreter would, minus its teardown of every object.

    After ``ev-energy run``, freeing what Dagster, pandas, DuckDB, statsmodels and GX built took the
    interpreter 3 s at exit (importing them and loading the definitions alone: 3.2-3.4 s at load 9),
    memory the system takes back at once. The steps before it are kept: threads joined (and the
    process pools' shutdown hooks), then the exit handlers (logging, multiprocessing), the streams
    flushed. Every file the run writes is closed before this (atomic writes, context managers).
    """
    shutdown = getattr(threading, "_shutdown", None)  # what the interpreter runs first at exit
    if shutdown is not None:
        shutdown()
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(code)


def _simulate(args: argparse.Namespace) -> int:
    from pipelines.simulate import simulate  # late: see the module docstring

    if args.end < args.start:
        raise ValueError(f"--end {args.end} is before --start {args.start}")
    summary = simulate(
        args.out,
        args.truth,
        vehicles=args.vehicles,
        start=args.start,
        end=args.end,
        seed=args.seed,
        rate=args.rate,
        progress=not args.no_progress,
        dem=args.dem,
    )
    print(summary)
    print(f"landing zone: {args.out.resolve()}\ntruth:        {args.truth.resolve()}")
    return 0


def fork_server_first(home: Path, short: bool) -> bool:
    """Whether ``ev-energy run`` starts the workers' fork server before it imports Dagster.

    Started first, the server imports its preload (statsmodels, scipy) on the other core while this
    process imports Dagster and the definitions. A long run's first pool dates the uploads; a short run
    on a history refits on a pool once the history holds 500 trips (the one-day daily run's first pool
    waited 1.1 s for the server; its model step took 8.6-9.3 s, 7.1-7.4 with the server started first).
    A short run on a new HOME has no history to refit, and may need no worker at all.
    """
    from pipelines.layout import HomeLayout

    return not short or HomeLayout(home).build_db.exists()


def _run(args: argparse.Namespace) -> int:
    os.environ.setdefault("GX_ANALYTICS_ENABLED", "false")
    # Before the definitions load, so the UI's resources (built from the environment) match this run's.
    os.environ["EV_ENERGY_LANDING"] = str(args.landing.resolve())
    os.environ["EV_ENERGY_HOME"] = str(args.home.resolve())
    from pipelines import settings
    from pipelines.quality.gx import validation_process

    # A short run (the schedule's day) would wait seconds for GX in its first validation; a separate
    # process imports it while this one starts. A long run keeps the memory instead.
    short = args.start and args.end and (args.end - args.start).days < settings.gx_process_days()
    if fork_server_first(args.home, bool(short)):
        from pipelines.workers import start_fork_server

        start_fork_server()
    with validation_process() if short else contextlib.nullcontext():
        # The one import of the Dagster layer from the library, late: `simulate` and `predict` need
        # no Dagster, and the definitions must see the environment set just above.
        from assets.runner import run_pipeline

        outcome = run_pipeline(
            args.landing, args.home, args.vehicle, args.start, args.end, verbose=args.verbose,
            full_tables=args.full_tables,
        )  # fmt: skip
    return 0 if outcome.success else 1


def _predict(args: argparse.Namespace) -> int:
    from pipelines.predict import load_fit, predict_macro, predict_trace  # late: see the module docstring

    macro_args = {
        "distance_km": "--distance-km",
        "duration_min": "--duration-min",
        "climb_m": "--climb-m",
        "descent_m": "--descent-m",
    }
    given = [flag for name, flag in macro_args.items() if getattr(args, name) is not None]
    if args.trace is not None and given:
        raise ValueError(
            f"{', '.join(given)}: not with --trace (the trace gives distance, time, climb and descent)"
        )
    extended = [
        f
        for f in ("--park-h", "--soc-start-pct", "--net-elevation-m")
        if getattr(args, f[2:].replace("-", "_")) is not None
    ]
    if extended and args.model != "extended":
        raise ValueError(f"{', '.join(extended)}: only for --model extended")
    if args.model == "extended":
        from pipelines.predict.inputs import extended_needs  # late: see the module docstring

        # Before the fit is read: what a planned trip needs is the first thing to say.
        extended_needs(
            {
                "park_h": args.park_h,
                "soc_start_pct": args.soc_start_pct,
                "net_elevation_m": args.net_elevation_m,
            }
        )
    if args.trace is None:
        if args.model != "macro":
            raise ValueError(f"--model {args.model} predicts from a speed profile: give --trace FILE")
        needed = {**macro_args, "ambient_c": "--ambient-c", "hvac_share": "--hvac-share"}
        missing = [flag for name, flag in needed.items() if getattr(args, name) is None]
        if missing:
            raise ValueError(f"the macro model needs {', '.join(missing)} (or a --trace FILE)")
    # Load and check the fit before the inputs are read: a missing fit is the first thing to say.
    fit = load_fit(args.model, args.year, args.vehicle, home=args.home, coefficients=args.coefficients)
    if args.trace is None:
        result = predict_macro(
            fit,
            distance_km=args.distance_km,
            duration_min=args.duration_min,
            idle_min=args.idle_min,
            ambient_c=args.ambient_c,
            hvac_share=args.hvac_share,
            climb_m=args.climb_m,
            descent_m=args.descent_m,
            levels=args.level,
        )
    else:
        result = predict_trace(
            fit,
            args.trace,
            ambient_c=args.ambient_c,
            hvac_share=args.hvac_share,
            levels=args.level,
            park_h=args.park_h,
            soc_start_pct=args.soc_start_pct,
            net_elevation_m=args.net_elevation_m,
        )
    if args.json:
        print(json.dumps(result.to_dict(), indent=2, default=str))
        for w in result.warnings:  # the JSON holds them too; stderr is for the person watching
            print(f"ev-energy predict: warning: {w}", file=sys.stderr)
    else:
        print(result.to_text())  # warnings are its last lines
    return 0


def _home(value: str) -> object:
    """``--home``: a folder, or an ``s3://bucket/prefix`` with this environment's endpoint and local folder."""
    from pipelines import settings  # late: see the module docstring

    return settings.home_location(value)


def _migrate_lake(args: argparse.Namespace) -> int:
    from pipelines.ingest.lake import migrate_lake  # late: see the module docstring
    from pipelines.ingest.stage import shard_locks
    from pipelines.layout import HomeLayout
    from pipelines.warehouse.store import Warehouse

    layout = HomeLayout(args.home)
    done = migrate_lake(layout.lake.root, lock=shard_locks(layout))
    print(
        f"moved {done.files} vehicle-day file(s) and {done.reports} report(s) into "
        f"{len(done.objects)} shard-day object(s) under {layout.lake.telemetry_root}, and "
        f"{done.quarantine_rows} quarantined vehicle-day(s) into their shards' quarantine objects"
    )
    if (done.objects or done.quarantine_rows) and layout.build_db.exists():
        warehouse = Warehouse(layout.root)
        with warehouse.connect() as con:
            warehouse.refresh_telemetry_view(con, layout.lake.root)
        print(f"republished {warehouse.publish()} with the telemetry view over the new objects")
    return 0


def _sql(args: argparse.Namespace) -> int:
    import csv

    import duckdb  # late: see the module docstring

    from pipelines import settings
    from pipelines.layout import HomeLayout

    warehouse = HomeLayout(args.home if args.home is not None else settings.home_dir()).warehouse
    if not warehouse.is_file():
        raise ValueError(f"no warehouse at {warehouse} (run `ev-energy run` first, or give --home)")
    try:
        with duckdb.connect(str(warehouse), read_only=True) as con:
            cursor = con.execute(args.query)
            columns = [d[0] for d in cursor.description or []]
            rows = cursor.fetchall() if columns else []
    except duckdb.Error as exc:  # bad SQL, a missing table, a write: DuckDB's first line names it
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(first) from None
    if not columns:
        return 0
    if args.csv:
        out = csv.writer(sys.stdout, lineterminator="\n")
        out.writerow(columns)
        out.writerows(rows)
        return 0
    from rich.console import Console
    from rich.table import Table

    table = Table(
        *columns,
        caption=f"{len(rows)} row(s)"
        if len(rows) <= SQL_MAX_ROWS
        else (f"first {SQL_MAX_ROWS} of {len(rows)} rows (--csv prints all)"),
    )
    for row in rows[:SQL_MAX_ROWS]:
        table.add_row(*(_cell(v) for v in row))
    Console().print(table)
    return 0


def _cell(value: object) -> str:
    """A value for the table view: NULL spelled out, floats to 6 significant digits."""
    if value is None:
        return "NULL"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


if __name__ == "__main__":
    sys.exit(main())
