"""The synthetic three-day scenario the warehouse tests build on (see synth.py)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, date, datetime
from pathlib import Path
from zoneinfo import ZoneInfo

from pipelines.warehouse import Warehouse, WarehouseStageResult, build_segments_stage, build_trips_stage
from pipelines.warehouse.rules import DEFAULT_RULES

from .synth import Row, Timeline

VEHICLE = "leaf01"
TZ = "Europe/Brussels"
D = date(2024, 1, 15)  # UTC+1 in January
D_PREV = date(2024, 1, 14)
D_NEXT = date(2024, 1, 16)


@dataclass(frozen=True)
class ExpectedTrip:
    """A trip by construction: label, first and last row (docs/warehouse.md), local day."""

    label: str
    start: datetime
    end: datetime
    day: date


def _utc(y: int, mo: int, d: int, h: int, mi: int) -> datetime:
    """Local wall time in TZ to UTC."""
    return datetime(y, mo, d, h, mi, tzinfo=ZoneInfo(TZ)).astimezone(UTC)


class Scenario:
    """Rows of D-1, D and D+1 and the trips they contain."""

    def __init__(self) -> None:
        self.tl = Timeline(VEHICLE, _utc(2024, 1, 14, 23, 40), TZ)
        self.expected: list[ExpectedTrip] = []
        self._cores: list[tuple[str, int, int]] = []
        tl = self.tl
        # D-1 23:40: pre-conditioning, then trip X across midnight into D (belongs to D-1).
        tl.stand(60, power=2.0, hvac=True)
        with self.trip("X"):
            tl.ramp(0, 30, 10, power=15)
            tl.drive(1500, 30, 6)
            tl.ramp(30, 0, 10, power=-8)
        tl.stand(60)
        # D 07:00: pre-conditioning 5 min (not a trip), then trip A with a lapse, hills, a light
        # stop, GPS loss, a position jump, a speed spike and dropped frames.
        tl.t = _utc(2024, 1, 15, 7, 0)
        tl.stand(300, power=3.0, hvac=True)
        with self.trip("A"):
            tl.ramp(0, 36, 12, power=20, hvac=True)
            tl.drive(300, 36, 10, climb_mps=0.1, hvac=True)
            tl.off(10)  # lapse inside the trip: an 11 s step
            tl.drive(200, 36, 8, climb_mps=-0.2, hvac=True)
            tl.ramp(36, 0, 12, power=-15, hvac=True)
            tl.stand(180, power=0.5, hvac=True)  # traffic light: part of the trip
            tl.ramp(0, 54, 15, power=30)
            tl.drive(100, 54, 12)
            tl.drive(20, 54, 12, gps_fix=False)
            tl.drive(1, 54, 12, position_jump=True)
            tl.drive(1, 54, 12, speed_spike=True)
            tl.drive(5, 54, 12, n_frames=300)
            tl.drive(173, 54, 12)
            tl.ramp(54, 0, 15, power=-20)
        tl.stand(120)
        # D 09:00: a 20 s crawl of 0.055 km: not a trip.
        tl.t = _utc(2024, 1, 15, 9, 0)
        tl.stand(10)
        tl.drive(20, 10, 3)
        tl.stand(10)
        # D 10:00: a 16 min standstill splits B1 / B2; a 10 min stop stays inside B2.
        tl.t = _utc(2024, 1, 15, 10, 0)
        with self.trip("B1"):
            tl.ramp(0, 40, 8, power=20)
            tl.drive(120, 40, 9)
            tl.ramp(40, 0, 8, power=-10)
        tl.stand(960)
        with self.trip("B2"):
            tl.ramp(0, 40, 8, power=20)
            tl.drive(120, 40, 9)
            tl.ramp(40, 0, 8, power=-10)
            tl.stand(600, power=0.4)
            tl.ramp(0, 40, 8, power=20)
            tl.drive(120, 40, 9)
            tl.ramp(40, 0, 8, power=-10)
        tl.stand(30)
        # D 12:00: a 700 s logger gap while driving splits G1 / G2 (gaps over 600 s end a trip).
        tl.t = _utc(2024, 1, 15, 12, 0)
        with self.trip("G1"):
            tl.ramp(0, 50, 10, power=25)
            tl.drive(200, 50, 11)
        tl.off(700)
        with self.trip("G2"):
            tl.drive(200, 50, 11)
            tl.ramp(50, 0, 10, power=-12)
        tl.stand(30)
        # D 18:00: a charge, with a few 3 km/h glitches while plugged in: never a trip.
        tl.t = _utc(2024, 1, 15, 18, 0)
        tl.stand(900, power=-6.6, charging=True)
        tl.stand(5, power=-6.6, charging=True, speed=3.0)
        tl.stand(900, power=-6.6, charging=True)
        # D 23:50: trip C runs past midnight into D+1 (belongs to D).
        tl.t = _utc(2024, 1, 15, 23, 50)
        tl.stand(20)
        with self.trip("C"):
            tl.ramp(0, 40, 10, power=20)
            tl.drive(1200, 40, 9, climb_mps=0.02)
            tl.ramp(40, 0, 10, power=-10)
        tl.stand(30)
        # D+1 08:00: trip E; then F1 / F2 split by a source_trip change without stopping.
        tl.t = _utc(2024, 1, 16, 8, 0)
        with self.trip("E"):
            tl.ramp(0, 45, 10, power=22)
            tl.drive(300, 45, 10)
            tl.ramp(45, 0, 10, power=-10)
        tl.stand(20)
        with self.trip("F1"):
            tl.drive(110, 45, 10, source_trip=1)
        with self.trip("F2"):
            tl.drive(110, 45, 10, source_trip=2)
        self._spans()

    def trip(self, label: str):
        """Context manager: the rows emitted inside form trip ``label`` (first to last moving row)."""
        scenario = self

        class _Mark:
            def __enter__(self) -> None:
                self.i = len(scenario.tl.rows)

            def __exit__(self, *exc: object) -> None:
                rows = scenario.tl.rows
                moving = [k for k in range(self.i, len(rows)) if rows[k].speed_kmh > 2]
                scenario._cores.append((label, moving[0], moving[-1]))

        return _Mark()

    def _spans(self) -> None:
        """Expected trips by the rule of docs/warehouse.md, applied to the rows in plain Python: the
        moving core widened over the car-on rows around it (< 15 min each side, no break, not into a
        neighbour); a source_trip's rows whole."""
        rows, cores = self.tl.rows, self._cores
        standstill, gap = DEFAULT_RULES.standstill_s, DEFAULT_RULES.gap_s

        def on(r: Row) -> bool:
            return not r.charging and (
                r.speed_kmh > 0.1 or r.hvac_on or abs(r.power_kw) >= DEFAULT_RULES.on_power_kw
            )

        def breaks(k: int) -> bool:  # the step ending at row k ends a trip
            prev, r = rows[k - 1], rows[k]
            return (r.ts - prev.ts).total_seconds() > gap or r.charging or r.source_trip != prev.source_trip

        def joins(k: int, core: int) -> bool:  # row k may widen the trip whose core ends at row core
            if rows[core].source_trip is not None:
                return rows[k].source_trip == rows[core].source_trip
            return on(rows[k]) and abs((rows[k].ts - rows[core].ts).total_seconds()) < standstill

        starts = []
        for n, (_, i0, _) in enumerate(cores):
            j = i0
            while j > 0 and not breaks(j) and joins(j - 1, i0) and (n == 0 or j - 1 > cores[n - 1][2]):
                j -= 1
            starts.append(j)
        for n, (label, _, i1) in enumerate(cores):
            k = i1
            nxt = starts[n + 1] if n + 1 < len(cores) else len(rows)
            while k + 1 < min(nxt, len(rows)) and not breaks(k + 1) and joins(k + 1, i1):
                k += 1
            start = rows[starts[n]].ts
            self.expected.append(ExpectedTrip(label, start, rows[k].ts, self.tl.local_date(start)))

    def write(self, lake_root: Path) -> None:
        self.tl.write(lake_root)

    def by_label(self, label: str) -> ExpectedTrip:
        return next(e for e in self.expected if e.label == label)

    def trip_id(self, label: str) -> str:
        return f"{VEHICLE}:{self.by_label(label).start.strftime('%Y%m%dT%H%M%SZ')}"


def build_days(
    wh: Warehouse, lake: Path, days: list[date], vehicle: str = VEHICLE, tz: str = TZ
) -> tuple[WarehouseStageResult, WarehouseStageResult]:
    """Trips, then segments, of ``days`` exactly as the assets build them (``pipelines.warehouse.stage``)."""
    by_vehicle = {vehicle: sorted(days)}
    return (
        build_trips_stage(wh, lake, by_vehicle, {vehicle: tz}),
        build_segments_stage(wh, lake, by_vehicle, {vehicle: tz}),
    )
