"""Simulated Nissan Leaf fleet: CAN logger dumps with known truth (``ev-energy simulate``).

Entry point: :func:`simulate`. The physics is in ``vehicle``, ``battery`` and ``climate``; use of the
car in ``drivers``, ``routes``, ``drivecycle``, ``trips`` and ``weather``; one vehicle's sessions and
truth in ``session``; encoding in ``frames`` and ``nmea``; faults in ``faults`` and ``writer``;
Parquet truth in ``truth``; the comparison with real data in ``realism``. See docs/simulator.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime, time, timedelta
from pathlib import Path
from typing import Literal
from zoneinfo import ZoneInfo

import numpy as np
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from pipelines.simulate.drivers import make_drivers
from pipelines.simulate.faults import FaultConfig
from pipelines.simulate.routes import build_routes
from pipelines.simulate.samples import Samples, concat, take
from pipelines.simulate.session import VehicleSim
from pipelines.simulate.truth import assign_trips, label_trips, write_truth
from pipelines.simulate.vehicle import fleet_params
from pipelines.simulate.weather import make_weather
from pipelines.simulate.writer import DayWriter

__all__ = ["FaultConfig", "SimulationSummary", "simulate"]

TIMEZONE = "Europe/Brussels"
MODEL = "nissan_leaf_2012"


@dataclass(frozen=True)
class SimulationSummary:
    """What a run wrote."""

    vehicles: int
    days_written: int
    driving_days: int
    trips: int
    km: float
    frames: int
    files: int


def _inside(child: Path, parent: Path) -> bool:
    c, p = child.resolve(), parent.resolve()
    return c == p or p in c.parents


def _vehicle_toml(mass_kg: float) -> str:
    return f'format = "candump"\ntimezone = "{TIMEZONE}"\nmodel = "{MODEL}"\nmass_kg = {mass_kg:.1f}\n'


def simulate(
    out: Path,
    truth: Path,
    *,
    vehicles: int = 1,
    start: date = date(2013, 1, 1),
    end: date = date(2014, 12, 31),
    seed: int = 0,
    rate: Literal["1hz", "full"] = "1hz",
    faults: FaultConfig | None = None,
    progress: bool = True,
    dem: Path | None = None,
) -> SimulationSummary:
    """Simulate ``vehicles`` Leafs from ``start`` to ``end`` (local days, inclusive).

    Writes ``out/<vid>/<vid>_<YYYY-MM-DD>.log.gz`` (candump -L), ``.nmea`` and ``vehicle.toml``, and the
    truth Parquet files under ``truth``. The same arguments give byte-identical files. ``dem``: also
    write a GeoTIFF DEM of the terrain every route crosses, with a public DEM's resolution and error
    (``simulate/dem.py``), for the pipeline's DEM altitude source (``EV_ENERGY_DEM``).
    """
    out, truth = Path(out), Path(truth)
    if _inside(truth, out):
        raise ValueError(f"truth folder {truth} must not be inside the landing zone {out}")
    if rate not in ("1hz", "full"):
        raise ValueError(f"rate must be '1hz' or 'full', not {rate!r}")
    if not 1 <= vehicles <= 999:
        raise ValueError("vehicles must be between 1 and 999")
    if end < start:
        raise ValueError("end is before start")
    if dem is not None and _inside(Path(dem), out):
        raise ValueError(f"DEM {dem} must not be inside the landing zone {out}")
    cfg = faults if faults is not None else FaultConfig()
    tz = ZoneInfo(TIMEZONE)
    weather = make_weather(start, end, seed, tz)
    days = [start + timedelta(days=i) for i in range((end - start).days + 1)]
    midnights = [datetime.combine(d, time(0), tz).timestamp() for d in days]
    midnights.append(datetime.combine(end + timedelta(days=1), time(0), tz).timestamp())
    params = fleet_params(np.random.default_rng([seed, 0xF1EE7]), vehicles)

    all_trips: list[dict] = []
    all_faults: list[dict] = []
    vehicle_rows: list[dict] = []
    days_written = driving_days = frames = files = 0
    route_lats: list[np.ndarray] = []
    route_lons: list[np.ndarray] = []
    bar = _progress(progress, len(days) * vehicles)
    try:
        for vi, p in enumerate(params):
            ss = np.random.SeedSequence([seed, vi])
            rng_plan, rng_fault, rng_gps, rng_file, rng_world = (
                np.random.default_rng(s) for s in ss.spawn(5)
            )
            home, routes = build_routes(rng_world)
            route_lats += [r.lat for r in routes.values()]
            route_lons += [r.lon for r in routes.values()]
            drivers = make_drivers(rng_world, 10)
            sim = VehicleSim(
                p, drivers, routes, weather, tz, cfg, rng_plan, rng_fault, rng_gps, day_seed=(seed, vi)
            )
            folder = out / p.vehicle_id
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "vehicle.toml").write_text(_vehicle_toml(p.mass_kg))
            files += 1
            writer = DayWriter(folder, p.vehicle_id, rate, cfg, rng_file)
            pending: list[Samples] = []
            for di, d in enumerate(days):
                n_before = len(sim.trips)
                pending += sim.simulate_day(d)
                driving_days += len(sim.trips) > n_before
                rows = concat(pending)
                cut = rows["sec"] < midnights[di + 1]
                if cut.any():
                    writer.write_day(d, take(rows, cut))
                elif len(sim.trips) == n_before:
                    writer.maybe_empty(d)
                pending = [take(rows, ~cut)] if (~cut).any() else []
                if bar is not None:
                    bar[0].advance(bar[1])
            if pending:  # a trip crossing the last midnight ends in the next day's files
                writer.write_day(end + timedelta(days=1), concat(pending))
            sim_faults = sim.fault_rows
            for f in sim_faults:
                f["file"] = writer.log_name(datetime.fromtimestamp(f["start_s"], tz).date())
            assign_trips(writer.fault_rows, sim.trips)
            all_faults += sim_faults + writer.fault_rows
            all_trips += sim.trips
            days_written += writer.days_written
            frames += writer.frames_written
            files += writer.files_written
            vehicle_rows.append(
                {**p.row(), "home_lat": home[0], "home_lon": home[1], "n_drivers": len(drivers)}
            )
    finally:
        if bar is not None:
            bar[0].stop()
    label_trips(all_trips, all_faults)
    write_truth(truth, all_trips, all_faults, vehicle_rows)
    if dem is not None:
        from pipelines.simulate.dem import write_dem  # why: rasterio loads only when asked for

        write_dem(Path(dem), np.concatenate(route_lats), np.concatenate(route_lons), seed)
    return SimulationSummary(
        vehicles=vehicles,
        days_written=days_written,
        driving_days=driving_days,
        trips=len(all_trips),
        km=float(sum(t["distance_km"] for t in all_trips)),
        frames=frames,
        files=files,
    )


def _progress(enabled: bool, total: int):
    """A rich progress bar over vehicle-days, or None."""
    if not enabled:
        return None
    prog = Progress(TextColumn("simulate"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn())
    prog.start()
    return prog, prog.add_task("days", total=total)
