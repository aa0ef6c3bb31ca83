"""Realism check: distributions the simulator should share with any real EV, against the TUM i3 trips.

The TUM data are a BMW i3 around Munich, not a Leaf around Brussels, so levels may differ (mass,
pack voltage, climate); what should agree is the shape: Wh/km falling then rising with mean speed
and rising in the cold, pack current and power within the same tens-of-amps / tens-of-kW ranges with
regen below traction, and a 1 Hz acceleration distribution peaked at zero with tails to about
±2-3 m/s². Both sides are reduced the same way: 1 Hz, trapezoid energy, acceleration as the speed
difference over one second, statistics over driving seconds (speed > 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np

from pipelines.ingest.formats.tum import read_tum_trip
from pipelines.simulate.drivers import make_drivers
from pipelines.simulate.faults import FaultConfig
from pipelines.simulate.routes import build_routes
from pipelines.simulate.samples import concat
from pipelines.simulate.session import VehicleSim
from pipelines.simulate.vehicle import fleet_params
from pipelines.simulate.weather import make_weather


@dataclass(frozen=True)
class Sample:
    """Per-trip summaries and pooled 1 Hz driving seconds of one data source."""

    name: str
    wh_per_km: np.ndarray
    mean_speed_kmh: np.ndarray
    ambient_c: np.ndarray
    current_a: np.ndarray  # 1 Hz, + = discharge, driving seconds
    power_kw: np.ndarray
    accel_mps2: np.ndarray


def _reduce_1hz(
    t_s: np.ndarray, speed: np.ndarray, volt: np.ndarray, cur: np.ndarray
) -> dict[str, np.ndarray]:
    """1 Hz means of a faster series (bins of whole seconds)."""
    sec = np.floor(t_s).astype(np.int64)
    sec -= sec.min()
    n = np.bincount(sec)
    ok = n > 0

    def mean(x: np.ndarray) -> np.ndarray:
        return (np.bincount(sec, weights=x) / np.maximum(n, 1))[ok]

    return {"speed": mean(speed), "power": mean(volt * cur) / 1000.0, "current": mean(cur)}


def _trip_summary(speed_kmh: np.ndarray, power_kw: np.ndarray) -> tuple[float, float]:
    """(Wh/km, mean speed km/h) of a 1 Hz trip by trapezoid."""
    e_kwh = float(np.sum((power_kw[1:] + power_kw[:-1]) * 0.5)) / 3600.0
    d_km = float(np.sum((speed_kmh[1:] + speed_kmh[:-1]) * 0.5)) / 3600.0
    dur_h = (speed_kmh.size - 1) / 3600.0
    return e_kwh / max(d_km, 1e-6) * 1000.0, d_km / max(dur_h, 1e-9)


def tum_sample(folder: Path) -> Sample:
    """All TUM trips in ``folder`` (``Trip*.csv[.gz]``), read with the project's TUM reader."""
    whkm, vmean, amb, cur, pw, acc = [], [], [], [], [], []
    for path in sorted(folder.glob("Trip*.csv*")):
        df = read_tum_trip(path)
        r = _reduce_1hz(
            df["time_s"].to_numpy(),
            df["speed_kmh"].fill_null(0.0).to_numpy(),
            df["battery_voltage_v"].fill_null(strategy="forward").to_numpy(),
            df["battery_current_a"].fill_null(0.0).to_numpy(),
        )
        w, v = _trip_summary(r["speed"], r["power"])
        whkm.append(w)
        vmean.append(v)
        amb.append(float(np.nanmean(df["ambient_c"].to_numpy())))
        drive = r["speed"] > 0
        cur.append(r["current"][drive])
        pw.append(r["power"][drive])
        acc.append(np.diff(r["speed"] / 3.6)[drive[1:]])
    return Sample(
        "TUM BMW i3",
        np.array(whkm),
        np.array(vmean),
        np.array(amb),
        *(np.concatenate(x) for x in (cur, pw, acc)),
    )


def sim_sample(start: date = date(2013, 1, 1), end: date = date(2013, 12, 31), seed: int = 0) -> Sample:
    """The default simulated Leaf over a period, in memory (nothing written), without faults."""
    tz = ZoneInfo("Europe/Brussels")
    weather = make_weather(start, end, seed, tz)
    p = fleet_params(np.random.default_rng([seed, 0xF1EE7]), 1)[0]
    ss = np.random.SeedSequence([seed, 0])
    rng_plan, rng_fault, rng_gps, _, rng_world = (np.random.default_rng(s) for s in ss.spawn(5))
    _, routes = build_routes(rng_world)
    sim = VehicleSim(
        p, make_drivers(rng_world, 10), routes, weather, tz, FaultConfig.none(), rng_plan, rng_fault, rng_gps
    )
    chunks = []
    d = start
    while d <= end:
        chunks += sim.simulate_day(d)
        d += timedelta(days=1)
    rows = concat([c for c in chunks if (c["mode"] != 2).any()])
    drive = rows["speed_kmh"] > 0
    trips = sim.trips
    whkm = np.array([t["energy_kwh"] / t["distance_km"] * 1000.0 for t in trips])
    vmean = np.array([t["distance_km"] / t["duration_h"] for t in trips])
    amb = np.array([t["mean_ambient_c"] for t in trips])
    v = rows["speed_kmh"] / 3.6
    same_session = np.diff(rows["sec"]) == 1
    acc = np.diff(v)[drive[1:] & same_session]
    return Sample(
        "simulated Leaf", whkm, vmean, amb, rows["current_a"][drive], rows["power_w"][drive] / 1000.0, acc
    )


def summary(s: Sample) -> dict[str, float]:
    """The compared figures of one source."""
    q = np.quantile
    cold = s.ambient_c < 8.0
    warm = s.ambient_c >= 15.0
    return {
        "trips": float(s.wh_per_km.size),
        "Wh/km median": float(np.median(s.wh_per_km)),
        "Wh/km p10": float(q(s.wh_per_km, 0.1)),
        "Wh/km p90": float(q(s.wh_per_km, 0.9)),
        "Wh/km cold (<8 °C) median": float(np.median(s.wh_per_km[cold])) if cold.any() else float("nan"),
        "Wh/km warm (>=15 °C) median": float(np.median(s.wh_per_km[warm])) if warm.any() else float("nan"),
        "mean speed median km/h": float(np.median(s.mean_speed_kmh)),
        "current p1 A": float(q(s.current_a, 0.01)),
        "current p50 A": float(q(s.current_a, 0.5)),
        "current p99 A": float(q(s.current_a, 0.99)),
        "power p1 kW": float(q(s.power_kw, 0.01)),
        "power p99 kW": float(q(s.power_kw, 0.99)),
        "share of seconds in regen": float(np.mean(s.power_kw < 0)),
        "accel sd m/s²": float(np.std(s.accel_mps2)),
        "accel p1 m/s²": float(q(s.accel_mps2, 0.01)),
        "accel p99 m/s²": float(q(s.accel_mps2, 0.99)),
        "share |accel| < 0.1": float(np.mean(np.abs(s.accel_mps2) < 0.1)),
    }


def figure(real: Sample, sim: Sample, path: Path) -> None:
    """Four panels, real against simulated: Wh/km vs mean speed and vs ambient, current and acceleration."""
    # Late, and with the file backend: only the realism figure needs matplotlib, on machines with no screen.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    for s, colour, size in ((sim, "tab:blue", 6), (real, "tab:red", 30)):
        ax[0, 0].scatter(s.mean_speed_kmh, s.wh_per_km, s=size, alpha=0.5, c=colour, label=s.name)
        ax[0, 1].scatter(s.ambient_c, s.wh_per_km, s=size, alpha=0.5, c=colour, label=s.name)
        ax[1, 0].hist(
            s.current_a,
            bins=np.arange(-150, 300, 5),
            density=True,
            histtype="step",
            color=colour,
            label=s.name,
        )
        ax[1, 1].hist(
            s.accel_mps2,
            bins=np.arange(-3.5, 3.5, 0.1),
            density=True,
            histtype="step",
            color=colour,
            label=s.name,
        )
    ax[0, 0].set(xlabel="trip mean speed (km/h)", ylabel="battery energy (Wh/km)", ylim=(0, 400))
    ax[0, 1].set(xlabel="mean ambient (°C)", ylabel="battery energy (Wh/km)", ylim=(0, 400))
    ax[1, 0].set(xlabel="pack current at 1 Hz, driving (A, + = discharge)", ylabel="density")
    ax[1, 1].set(xlabel="acceleration at 1 Hz (m/s²)", ylabel="density", yscale="log")
    for a in ax.ravel():
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle("Simulated Leaf (Brussels) against real BMW i3 trips (TUM, Munich)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
