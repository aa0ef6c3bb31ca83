"""Synthetic telemetry_1hz partitions with drives whose trip values are known exactly.

A :class:`Timeline` appends 1 Hz rows (UTC) phase by phase: parked with the climate on, driving at
given speeds and powers, a stop, a charge, logger off. Step columns are filled the way ingest does
(trapezoids over the real time step; ``lapse_s``/step columns NULL on the first row of each local-day
partition). :meth:`Timeline.write` splits the rows by local day into the lake layout of
docs/contracts.md §2. :func:`reference_trip` recomputes a trip's regressors in plain Python from the
rows, independently of the SQL.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from datetime import date, datetime, timedelta
from pathlib import Path
from zoneinfo import ZoneInfo

import pyarrow as pa
import pytest

from pipelines.ingest import TELEMETRY_SCHEMA, write_partition
from pipelines.ingest.derive import MAX_INTEGRATE_GAP_S

# The lake's own contract (docs/contracts.md §2): the synthetic partitions are what ingest writes.
SCHEMA = TELEMETRY_SCHEMA.remove_metadata()


@dataclass
class Row:
    """One second of telemetry (only the columns trips use vary; the rest are plausible constants)."""

    ts: datetime
    speed_kmh: float
    power_kw: float
    alt_m: float
    ambient_c: float
    hvac_on: bool
    charging: bool
    soc_pct: float
    n_frames: int = 760
    gps_fix: bool = True
    position_jump: bool = False
    speed_spike: bool = False
    source_trip: int | None = None


@dataclass
class Timeline:
    """Builds rows second by second from ``start`` (UTC)."""

    vehicle_id: str
    start: datetime
    timezone: str = "Europe/Brussels"
    rows: list[Row] = field(default_factory=list)
    alt_m: float = 50.0
    ambient_c: float = 5.0
    soc_pct: float = 80.0
    #: A battery that counts: each second's energy lowers the true SOC by power / 3600 / this (kWh per
    #: SOC percent), and rows report it rounded to 0.1 %, as a Leaf's 0x55B does. None: SOC constant.
    kwh_per_soc_pct: float | None = None
    true_kwh: float = 0.0  # every second's energy, logged or lapsed (the truth a lapse hides)

    def __post_init__(self) -> None:
        self.t = self.start
        self.true_soc = self.soc_pct

    def _count(self, power: float) -> None:
        self.true_kwh += power / 3600
        if self.kwh_per_soc_pct is not None:
            self.true_soc -= power / 3600 / self.kwh_per_soc_pct
            self.soc_pct = round(self.true_soc, 1)

    def _emit(self, speed: float, power: float, hvac: bool, charging: bool = False, **kw: object) -> Row:
        self._count(power)
        row = Row(self.t, speed, power, self.alt_m, self.ambient_c, hvac, charging, self.soc_pct, **kw)
        self.rows.append(row)
        self.t += timedelta(seconds=1)
        return row

    def lapse(self, powers: list[float]) -> None:
        """The car goes on (one second per power, kW) while the logger records nothing."""
        for power in powers:
            self._count(power)
            self.t += timedelta(seconds=1)

    def stand(
        self, seconds: int, power: float = 0.3, hvac: bool = False, charging: bool = False, speed: float = 0.0
    ) -> None:
        """Rows at standstill (or at ``speed`` while charging, to test that charging never moves)."""
        for _ in range(seconds):
            self._emit(speed, power, hvac, charging)

    def drive(
        self,
        seconds: int,
        speed: float,
        power: float,
        climb_mps: float = 0.0,
        hvac: bool = False,
        **kw: object,
    ) -> None:
        """Rows at constant ``speed`` and ``power``; altitude changes by ``climb_mps`` per second."""
        for _ in range(seconds):
            self.alt_m += climb_mps
            self._emit(speed, power, hvac, **kw)

    def ramp(self, v0: float, v1: float, seconds: int, power: float, hvac: bool = False) -> None:
        """Rows with speed linear from v0 (exclusive) to v1 (inclusive)."""
        for k in range(1, seconds + 1):
            self._emit(v0 + (v1 - v0) * k / seconds, power, hvac)

    def off(self, seconds: int) -> None:
        """Logger off: time passes, no rows."""
        self.t += timedelta(seconds=seconds)

    def local_date(self, ts: datetime) -> date:
        return ts.astimezone(ZoneInfo(self.timezone)).date()

    def write(self, lake_root: Path) -> list[Path]:
        """Write each local day into its shard-day object (other vehicles' rows stay); returns the objects."""
        by_day: dict[date, list[Row]] = {}
        for r in self.rows:
            by_day.setdefault(self.local_date(r.ts), []).append(r)
        out = []
        for d, rows in sorted(by_day.items()):
            cols: dict[str, list] = {name: [] for name in SCHEMA.names}
            prev: Row | None = None
            for r in rows:
                dt = (r.ts - prev.ts).total_seconds() if prev else None
                # Ingest integrates nothing across a step longer than MAX_INTEGRATE_GAP_S.
                w = 1.0 if dt is not None and dt <= MAX_INTEGRATE_GAP_S else 0.0
                vals = {
                    "vehicle_id": self.vehicle_id,
                    "ts": r.ts,
                    "source": "candump",
                    "source_trip": r.source_trip,
                    "battery_voltage_v": 380.0,
                    "battery_current_a": r.power_kw * 1000 / 380.0,
                    "battery_power_kw": r.power_kw,
                    "soc_pct": r.soc_pct,
                    "gids": r.soc_pct * 2.81,
                    "ambient_c": r.ambient_c,
                    "hvac_on": r.hvac_on,
                    "heater_power_w": 0.0,
                    "charge_limit_kw": 50.0,
                    "discharge_limit_kw": 90.0,
                    "speed_can_kmh": r.speed_kmh,
                    "speed_gps_kmh": r.speed_kmh,
                    "speed_kmh": r.speed_kmh,
                    "speed_source": "can",
                    "lat": 50.85 if r.gps_fix else None,
                    "lon": 4.35 if r.gps_fix else None,
                    "alt_m": r.alt_m,
                    "alt_smooth_m": r.alt_m,
                    "step_distance_km": w * (prev.speed_kmh + r.speed_kmh) / 2 * dt / 3600 if prev else None,
                    "accel_mps2": 0.0,
                    "step_energy_kwh": w * (prev.power_kw + r.power_kw) / 2 * dt / 3600 if prev else None,
                    "n_frames": r.n_frames,
                    "lapse_s": dt,
                    "is_lapse": dt is not None and dt > 3,
                    "gps_fix": r.gps_fix,
                    "position_jump": r.position_jump,
                    "speed_spike": r.speed_spike,
                    "charging": r.charging,
                    "quality_flags": 0,
                }
                for k, v in vals.items():
                    cols[k].append(v)
                prev = r
            # Through the lake's own writer: the synthetic vehicle joins its shard-day objects.
            path = write_partition(lake_root, self.vehicle_id, d, pa.table(cols, schema=SCHEMA), {})
            out.append(path)
        return out


def _pos_neg(p0: float, p1: float, dt: float) -> tuple[float, float]:
    """Positive and negative (magnitude) parts of the linear power p0 -> p1 over dt s, kWh."""
    if p0 >= 0 and p1 >= 0:
        return (p0 + p1) / 2 * dt / 3600, 0.0
    if p0 <= 0 and p1 <= 0:
        return 0.0, -(p0 + p1) / 2 * dt / 3600
    # The zero crossing splits the step into two triangles.
    hi, lo = max(p0, p1), min(p0, p1)
    frac_hi = hi / (hi - lo)
    return hi * frac_hi * dt / 2 / 3600, -lo * (1 - frac_hi) * dt / 2 / 3600


def reference_trip(rows: list[Row], start: datetime, end: datetime) -> dict[str, float]:
    """Trip quantities recomputed in Python from all rows (steps of rows start < ts <= end)."""
    trip = [r for r in rows if start <= r.ts <= end]
    out = dict.fromkeys(
        [
            "distance_km",
            "aero",
            "kinetic",
            "kinetic_pos",
            "kinetic_neg",
            "climb_m",
            "descent_m",
            "energy_kwh",
            "traction_kwh",
            "regen_kwh",
            "amb_t",
            "t",
            "hvac_t",
        ],
        0.0,
    )
    lapses, longest = 0, 0.0
    for prev, r in itertools.pairwise(trip):
        dt = (r.ts - prev.ts).total_seconds()
        d = (prev.speed_kmh + r.speed_kmh) / 2 * dt / 3600
        dv2 = r.speed_kmh**2 - prev.speed_kmh**2
        pos, neg = _pos_neg(prev.power_kw, r.power_kw, dt)
        out["distance_km"] += d
        out["aero"] += r.speed_kmh**2 * d
        out["kinetic"] += abs(dv2)
        out["kinetic_pos"] += max(dv2, 0)
        out["kinetic_neg"] += max(-dv2, 0)
        out["climb_m"] += max(r.alt_m - prev.alt_m, 0)
        out["descent_m"] += max(prev.alt_m - r.alt_m, 0)
        out["energy_kwh"] += (prev.power_kw + r.power_kw) / 2 * dt / 3600
        out["traction_kwh"] += pos
        out["regen_kwh"] += neg
        out["amb_t"] += r.ambient_c * dt
        out["hvac_t"] += dt if r.hvac_on else 0.0
        out["t"] += dt
        lapses += dt > 3
        longest = max(longest, dt)
    duration_h = (end - start).total_seconds() / 3600
    # Mean speed and the macro aero term use the driving time, first to last moving second (a block
    # without motion, which has neither, keeps the duration).
    moving = [r.ts for r in trip if r.speed_kmh > 0.1]
    driving_h = (moving[-1] - moving[0]).total_seconds() / 3600 if moving else duration_h
    mean_amb = out.pop("amb_t") / out["t"]
    hvac_share = out.pop("hvac_t") / out.pop("t")
    out.update(
        n_samples=len(trip),
        duration_h=duration_h,
        mean_speed_kmh=out["distance_km"] / driving_h,
        aero_macro=(out["distance_km"] / driving_h) ** 2 * out["distance_km"],
        aux=abs(20 - mean_amb) * hvac_share * duration_h,
        cmf=out["kinetic"] / out["distance_km"] / 12960 if out["distance_km"] else math.nan,
        mean_ambient_c=mean_amb,
        hvac_share=hvac_share,
        regen_share=out["regen_kwh"] / out["traction_kwh"] if out["traction_kwh"] else math.nan,
        soc_start_pct=trip[0].soc_pct,
        soc_end_pct=trip[-1].soc_pct,
        lapse_count=lapses,
        longest_lapse_s=longest,
    )
    assert math.isfinite(out["cmf"]) or not moving
    return out


def assert_same_rows(one: list[tuple], two: list[tuple]) -> None:
    """Two table dumps equal row by row, floats up to the order of summation (which rows of context a
    pass reads changes it)."""
    assert len(one) == len(two)
    for a, b in zip(one, two, strict=True):
        want = [pytest.approx(y, rel=1e-12, abs=1e-9) if isinstance(y, float) else y for y in b]
        assert list(a) == want
