"""One vehicle through its days: key-on sessions, trips, charging, and the truth of each trip.

A session is what the logger records between wake-up and sleep:

    key on -> standing (5-40 s, plus pre-conditioning with the climate on) -> drive (with stops of
    1-10 min with the car on) -> standing after arrival (5-60 s) -> key off

and, when the car is plugged in on arrival, a charging session 0.5-3 min later whose first 10-20 min
are logged (current into the pack, speed 0). Between a key-off and the next key-on the car is always
parked for at least ``trips.MIN_PARK_S``.

Trip truth (docs/simulator.md): a trip is the samples of one session, key-on to key-off (the car is
on throughout: auxiliaries draw at least 0.35 kW); standing after key-on, pre-conditioning with the
climate on, the stops with the car on and standing after arrival are all inside it. Energies are
trapezoids over those 1 Hz samples, the pipeline's definitions (model.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date, datetime, time, timedelta
from zoneinfo import ZoneInfo

import numpy as np
from scipy.signal import lfilter

from pipelines.simulate import battery, climate, drivecycle, faults
from pipelines.simulate.drivers import Driver
from pipelines.simulate.routes import DS_M, M_PER_DEG_LAT, M_PER_DEG_LON, Route
from pipelines.simulate.samples import Samples, empty
from pipelines.simulate.trips import MIN_PARK_S, PlannedTrip, plan_day
from pipelines.simulate.vehicle import PowerFlow, VehicleParams, power_flow
from pipelines.simulate.weather import Weather

MOVING_KMH = 0.0  # a sample is moving when its speed is above this
MIN_SPEED_MPS = 0.06  # true speeds are 0 or above this, so the CAN speed (0.01 km/h steps) agrees


@dataclass
class VehicleState:
    """What carries over from one session to the next."""

    soc_pct: float
    t_pack_c: float
    last_off_s: float  # epoch of the last key-off (or end of the logged charge)
    charging_since_s: float | None = None  # plugged in since (epoch), unlogged part of a charge
    free_at_s: float = 0.0  # earliest next key-on


@dataclass
class VehicleSim:
    """Simulates one vehicle day by day; collects truth and trip faults as it goes."""

    params: VehicleParams
    drivers: list[Driver]
    routes: dict[str, Route]
    weather: Weather
    tz: ZoneInfo
    cfg: faults.FaultConfig
    rng_plan: np.random.Generator
    rng_fault: np.random.Generator
    rng_gps: np.random.Generator
    day_seed: tuple[int, ...] = (0, 0)  # (seed, vehicle index): each day's plan has its own generator
    state: VehicleState = field(init=False)
    trips: list[dict] = field(default_factory=list)
    fault_rows: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.state = VehicleState(soc_pct=self.params.charge_target_pct, t_pack_c=10.0, last_off_s=0.0)

    # ----------------------------------------------------------------- planning
    def local_epoch(self, d: date, hours: float) -> float:
        """Epoch of ``hours`` after local midnight of ``d`` (clock time, DST-aware)."""
        base = datetime.combine(d, time(0), self.tz) + timedelta(hours=hours)
        # Re-localise: a wall-clock hour on a DST day is what people plan by.
        wall = base.replace(tzinfo=None)
        return datetime.combine(wall.date(), wall.time(), self.tz).timestamp()

    def simulate_day(self, d: date) -> list[Samples]:
        """All sessions (and charge logs) that start on local day ``d``."""
        chunks: list[Samples] = []
        # A day's plan comes from its own generator, so the calendar (which days are driven, where)
        # does not shift when the physics of earlier days draws a different number of numbers.
        plan = plan_day(np.random.default_rng([*self.day_seed, d.toordinal()]), d, self.drivers)
        prev_arrival: float | None = None
        for trip in plan:
            if trip.depart_h is not None:
                wish = self.local_epoch(d, trip.depart_h)
            else:
                wish = (prev_arrival or self.state.free_at_s) + trip.after_min * 60.0
            if wish > self.local_epoch(d, 24.0) + 3 * 3600:  # the day ran out: the plan stops here
                break
            arrival, new = self.session(trip, wish, d)
            chunks += new
            prev_arrival = arrival
        return chunks

    # ----------------------------------------------------------------- sessions
    def _soc_at(self, t: float) -> float:
        """SOC at key-on, adding the unlogged part of a charge since the car was plugged in."""
        st, p = self.state, self.params
        if st.charging_since_s is not None:
            gained = p.charger_kw * 0.88 * (t - st.charging_since_s) / 3600.0 / p.capacity_kwh * 100.0
            st.soc_pct = min(p.charge_target_pct, st.soc_pct + max(gained, 0.0))
            st.charging_since_s = None
        if st.soc_pct < 15.0:  # charged somewhere unlogged (a public charger) before this trip
            st.soc_pct = 80.0
        return st.soc_pct

    def _t_pack_at(self, t: float, ambient: float) -> float:
        """Pack temperature after parking: relaxes to ambient (garage a few degrees warmer)."""
        st = self.state
        park_h = max(t - st.last_off_s, 0.0) / 3600.0
        target = ambient + 3.0
        st.t_pack_c = target + (st.t_pack_c - target) * np.exp(-park_h / 6.0)
        return st.t_pack_c

    def _electric(
        self, v: np.ndarray, a: np.ndarray, grade: np.ndarray, other_w: np.ndarray, soc0: float, t0: float
    ) -> tuple[PowerFlow, dict[str, np.ndarray]]:
        """Power flow and battery response; two passes so the caps see the SOC and temperature."""
        p = self.params
        soc = np.full(v.size, soc0)
        tp = np.full(v.size, t0)
        for _ in range(2):
            cap_kw = battery.charge_cap_kw(p.regen_max_kw, soc, tp)
            flow = power_flow(p, v, a, grade, cap_kw * 1000.0)
            pw = flow.motor_elec_w + other_w
            r = battery.resistance_ohm(p.r_pack_ohm, tp)
            ocv = battery.ocv_v(soc)
            cur = battery.current_a(pw, ocv, r)
            soc = battery.soc_track(soc0, cur, p.capacity_ah)
            tp = battery.pack_temperature(t0, cur, r)
        volt = ocv - r * cur
        elec = {
            "power_w": volt * cur,
            "voltage_v": volt,
            "current_a": cur,
            "soc_pct": soc,
            "ocv_v": ocv,
            "r_ohm": r,
            "t_pack_c": tp,
            "charge_lim_kw": cap_kw,
            "discharge_lim_kw": battery.discharge_cap_kw(p.discharge_max_kw, soc, tp),
        }
        return flow, elec

    def session(self, trip: PlannedTrip, wish_depart: float, d: date) -> tuple[float, list[Samples]]:
        """Simulate one key-on session for a planned trip; returns (arrival epoch, chunks)."""
        p, rng = self.params, self.rng_plan
        driver = self.drivers[trip.driver]
        route = self.routes[trip.route]
        amb_dep = float(self.weather.ambient_c(wish_depart))
        clim_on = climate.climate_wanted(rng, driver, amb_dep)
        stand_s = int(rng.integers(5, 41))
        pre_s = int(rng.integers(120, 601)) if (clim_on and rng.random() < driver.precond_prob) else 0
        key_on = int(round(wish_depart)) - stand_s - pre_s
        key_on = max(key_on, int(np.ceil(self.state.free_at_s)))
        depart = key_on + stand_s + pre_s
        local_hour = (depart - self.local_epoch(d, 0.0)) / 3600.0
        cyc = drivecycle.drive(route, driver, rng, local_hour % 24.0, d.weekday() < 5, trip.car_on_stops_s)
        v_drive = np.where(cyc.v_mps < MIN_SPEED_MPS, 0.0, cyc.v_mps)
        post_s = int(rng.integers(5, 61))
        n_pre = stand_s + pre_s
        v = np.concatenate([np.zeros(n_pre), v_drive, np.zeros(post_s)])
        s = np.concatenate([np.zeros(n_pre), cyc.s_m, np.full(post_s, cyc.s_m[-1])])
        n = v.size
        sec = key_on + np.arange(n, dtype=np.int64)
        idx = np.minimum((s / DS_M).astype(np.int64), route.s_m.size - 1)
        a = np.gradient(v)
        grade = route.grade[idx]
        ambient = self.weather.ambient_c(sec + 0.5)
        soak = 1.0 - float(np.exp(-max(key_on - self.state.last_off_s, 0.0) / 7200.0))
        clim = climate.climate_trace(p, driver, clim_on, ambient, np.arange(n, dtype=float), soak)
        aux_w = np.full(n, p.base_aux_kw * 1000.0)
        soc0 = self._soc_at(key_on)
        t0 = self._t_pack_at(key_on, float(ambient[0]))
        flow, el = self._electric(v, a, grade, aux_w + clim.hvac_w, soc0, t0)

        chunk = empty(n)
        chunk["sec"] = sec
        chunk["mode"][n_pre : n - post_s] = 1
        chunk["speed_kmh"] = v * 3.6
        for k in ("power_w", "voltage_v", "current_a", "soc_pct", "charge_lim_kw", "discharge_lim_kw"):
            chunk[k] = el[k]
        chunk["gids"] = p.gids_new * p.soh_pct / 100.0 * el["soc_pct"] / 100.0
        chunk["soh_pct"][:] = p.soh_pct
        chunk["ambient_c"] = ambient
        chunk["hvac_on"] = clim.on
        chunk["ac_on"] = clim.ac
        chunk["defrost_on"] = clim.defrost
        chunk["heater_w"] = clim.heater_w
        chunk["startup"][0] = True
        self._gps(chunk, route, idx, v)

        # --- truth of the trip and its faults
        # The trip is the whole session (the car is on from key-on to key-off); faults are placed in
        # its moving part [i0, i1], as before the trip rule widened (the same draws, the same files).
        moving = np.flatnonzero(v * 3.6 > MOVING_KMH)
        i0, i1 = int(moving[0]), int(moving[-1])
        trip_id = f"{p.vehicle_id}:{datetime.fromtimestamp(int(sec[0]), tz=ZoneInfo('UTC')):%Y%m%dT%H%M%SZ}"
        w = slice(0, n)
        self._trip_faults(chunk, trip_id, i0, i1, v)
        elev = np.interp(s, route.s_m, route.elev_m)
        row = self._truth_row(trip_id, trip, driver, route, chunk, flow, el, clim, aux_w, w, cyc, elev)
        keep = ~chunk["drop"][w]
        sev, de, dd = faults.trip_severity(el["power_w"][w], v[w], keep)
        row.update(severity=sev, lapse_energy_error_kwh=de, lapse_distance_error_km=dd)
        self.trips.append(row)

        # --- after the drive: key-off, maybe plug in
        key_off = int(sec[-1]) + 1
        st = self.state
        st.soc_pct = float(el["soc_pct"][-1] - 100.0 * el["current_a"][-1] / 3600.0 / p.capacity_ah)
        st.t_pack_c = float(el["t_pack_c"][-1])
        st.last_off_s = key_off
        chunks = [chunk]
        soc_end = st.soc_pct
        if trip.dest_home:
            plug = soc_end < 35.0 or (soc_end < 85.0 and rng.random() < driver.charge_habit)
        else:
            plug = soc_end < 30.0 or rng.random() < 0.12
        if plug and soc_end < p.charge_target_pct - 2.0:
            chunks.append(self._charge(key_off + int(rng.integers(30, 181)), route, rng))
        else:
            st.free_at_s = key_off + MIN_PARK_S
        return float(sec[i1]), chunks

    def _charge(self, start: int, route: Route, rng: np.random.Generator) -> Samples:
        """The logged first 10-20 minutes of a charge: current into the pack at standstill."""
        p, st = self.params, self.state
        n = int(rng.integers(600, 1201))
        sec = start + np.arange(n, dtype=np.int64)
        ambient = self.weather.ambient_c(sec + 0.5)
        t0 = self._t_pack_at(start, float(ambient[0]))
        ramp = np.clip(np.arange(n) / 20.0, 0.0, 1.0)
        # The BMS tapers the charger to its charge-power limit when the pack is cold or nearly full.
        # The limit falls as SOC rises, so the power is held at the limit of the highest SOC the
        # logged minutes could reach: never above the limit reported in any second.
        charger_w = 0.9 * p.charger_kw * 1000.0 - 0.6 * p.base_aux_kw * 1000.0
        soc_max = st.soc_pct + 100.0 * charger_w * n / 3.6e6 / p.capacity_kwh
        cap_w = float(battery.charge_cap_kw(p.regen_max_kw, np.array(soc_max), np.array(t0))) * 1000.0
        p_in = -min(charger_w, cap_w) * ramp
        r = battery.resistance_ohm(p.r_pack_ohm, t0)
        soc = np.full(n, st.soc_pct)
        for _ in range(2):
            ocv = battery.ocv_v(soc)
            cur = battery.current_a(p_in, ocv, r)
            soc = battery.soc_track(st.soc_pct, cur, p.capacity_ah)
        volt = ocv - r * cur
        tp = battery.pack_temperature(t0, cur, np.full(n, r))
        chunk = empty(n)
        chunk["sec"] = sec
        chunk["mode"][:] = 2
        chunk["power_w"] = volt * cur
        chunk["voltage_v"] = volt
        chunk["current_a"] = cur
        chunk["soc_pct"] = soc
        chunk["gids"] = p.gids_new * p.soh_pct / 100.0 * soc / 100.0
        chunk["soh_pct"][:] = p.soh_pct
        chunk["charge_lim_kw"] = battery.charge_cap_kw(p.regen_max_kw, soc, tp)
        chunk["discharge_lim_kw"] = battery.discharge_cap_kw(p.discharge_max_kw, soc, tp)
        chunk["ambient_c"] = ambient
        chunk["startup"][0] = True
        last = np.full(n, route.s_m.size - 1)
        self._gps(chunk, route, last, np.zeros(n))
        st.soc_pct = float(soc[-1])
        st.t_pack_c = float(tp[-1])
        st.charging_since_s = float(sec[-1])
        st.last_off_s = float(sec[-1] + 1)
        st.free_at_s = float(sec[-1] + 1) + MIN_PARK_S
        return chunk

    # ----------------------------------------------------------------- GPS
    def _gps(self, chunk: Samples, route: Route, idx: np.ndarray, v: np.ndarray) -> None:
        """Receiver output: truth plus error correlated from second to second (AR(1))."""
        rng, n = self.rng_gps, idx.size
        sigma_h = rng.uniform(2.0, 5.0)  # horizontal error sd for this session, m
        sigma_v = sigma_h * rng.uniform(2.5, 4.0)  # several times that vertically
        warm = 300

        def ar1(phi: float, sd: float) -> np.ndarray:
            w = rng.normal(0.0, sd * np.sqrt(1 - phi**2), n + warm)
            return lfilter([1.0], [1.0, -phi], w)[warm:]

        east, north = ar1(np.exp(-1 / 40), sigma_h / np.sqrt(2)), ar1(np.exp(-1 / 40), sigma_h / np.sqrt(2))
        up = ar1(np.exp(-1 / 90), sigma_v)
        chunk["gps_fix"][:] = True
        chunk["gps_lat"] = route.lat[idx] + north / M_PER_DEG_LAT
        chunk["gps_lon"] = route.lon[idx] + east / M_PER_DEG_LON
        chunk["gps_alt"] = route.elev_m[idx] + up
        chunk["gps_sog_kn"] = np.abs(v * 1.943844 + rng.normal(0, 0.08, n))
        chunk["gps_course"] = (route.heading_deg[idx] + rng.normal(0, 1.5, n)) % 360.0
        chunk["gps_sats"][:] = int(rng.integers(6, 12))
        chunk["gps_hdop"][:] = round(float(sigma_h / 3.0 + rng.uniform(0.3, 0.6)), 1)

    # ----------------------------------------------------------------- faults
    def _fault(
        self, trip_id: str | None, sec: np.ndarray, a: int, b: int, kind: str, sev: float, detail: str
    ) -> None:
        self.fault_rows.append(
            {
                "vehicle_id": self.params.vehicle_id,
                "start_s": float(sec[a]),
                "end_s": float(sec[min(b, sec.size - 1)]) + 1.0,
                "kind": kind,
                "severity": sev,
                "trip_id": trip_id,
                "detail": detail,
            }
        )

    def _trip_faults(self, chunk: Samples, trip_id: str, i0: int, i1: int, v: np.ndarray) -> None:
        """Lapses and GPS faults inside the trip window [i0, i1]."""
        rng, cfg, sec = self.rng_fault, self.cfg, chunk["sec"]
        pw = chunk["power_w"]
        n_w = i1 - i0 + 1
        if n_w < 60:
            return
        target = faults.target_severity(rng, cfg) if n_w > 400 else None
        if target is not None:
            placed = faults.place_targeted_lapse(rng, pw[i0 : i1 + 1], v[i0 : i1 + 1], target)
            if placed is not None:
                start, length, sev = placed
                a = i0 + start
                chunk["drop"][a : a + length] = True
                self._fault(
                    trip_id, sec, a, a + length - 1, "time_lapse", sev, f"{length} s, targeted {target:.3f}"
                )
        for length in faults.lapse_lengths(rng, cfg):
            if n_w < length + 20:
                continue
            a = i0 + 5 + int(rng.integers(0, n_w - length - 10))
            keep = np.ones(n_w, dtype=bool)
            keep[a - i0 : a - i0 + length] = False
            sev = faults.trip_severity(pw[i0 : i1 + 1], v[i0 : i1 + 1], keep)[0]
            chunk["drop"][a : a + length] = True
            self._fault(trip_id, sec, a, a + length - 1, "time_lapse", sev, f"{length} s")
        gps_kinds = (
            ("gps_loss", cfg.gps_loss_prob),
            ("frozen_position", cfg.frozen_position_prob),
            ("position_jump", cfg.position_jump_prob),
            ("speed_spike", cfg.speed_spike_prob),
            ("altitude_step", cfg.altitude_step_prob),
        )
        for kind, prob in gps_kinds:
            if rng.random() >= prob:
                continue
            length = {
                "gps_loss": (5, 90),
                "frozen_position": (5, 60),
                "position_jump": (1, 6),
                "speed_spike": (1, 2),
                "altitude_step": (30, 300),
            }[kind]
            ln = int(rng.integers(length[0], length[1] + 1))
            ln = min(ln, n_w - 4)
            a = i0 + 2 + int(rng.integers(0, max(n_w - ln - 3, 1)))
            sl = slice(a, a + ln)
            detail = f"{ln} s"
            if kind == "gps_loss":
                chunk["gps_fix"][sl] = False
            elif kind == "frozen_position":
                chunk["gps_lat"][sl] = chunk["gps_lat"][a]
                chunk["gps_lon"][sl] = chunk["gps_lon"][a]
            elif kind in ("position_jump", "speed_spike"):
                dist = rng.uniform(60.0, 400.0) if kind == "position_jump" else rng.uniform(80.0, 200.0)
                ang = rng.uniform(0, 2 * np.pi)
                chunk["gps_lat"][sl] += dist * np.cos(ang) / M_PER_DEG_LAT
                chunk["gps_lon"][sl] += dist * np.sin(ang) / M_PER_DEG_LON
                detail += f", {dist:.0f} m"
            else:
                step = rng.choice([-1, 1]) * rng.uniform(10.0, 40.0)
                chunk["gps_alt"][sl] += step
                detail += f", {step:+.0f} m"
            self._fault(trip_id, sec, a, a + ln - 1, kind, 0.0, detail)

    # ----------------------------------------------------------------- truth
    def _truth_row(self, trip_id, trip, driver, route, chunk, flow, el, clim, aux_w, w, cyc, elev) -> dict:
        def tz(x: np.ndarray) -> float:
            x = x[w]
            return float(np.sum((x[1:] + x[:-1]) * 0.5)) / 3.6e6 if x.size > 1 else 0.0

        sec, v = chunk["sec"], chunk["speed_kmh"][w] / 3.6
        pw = el["power_w"]
        # Altitude along the trip at each sample, from the route's terrain (truth, no GPS error).
        dh = np.diff(elev[w])
        start = datetime.fromtimestamp(int(sec[w.start]), tz=ZoneInfo("UTC"))
        return {
            "vehicle_id": self.params.vehicle_id,
            "trip_id": trip_id,
            "date": start.astimezone(self.tz).date(),
            "start_ts": int(sec[w.start]),
            "end_ts": int(sec[w.stop - 1]),
            "n_samples": w.stop - w.start,
            "distance_km": float(np.sum((v[1:] + v[:-1]) * 0.5)) / 1000.0,
            "duration_h": (w.stop - 1 - w.start) / 3600.0,
            "climb_m": float(np.sum(np.maximum(dh, 0.0))),
            "descent_m": float(np.sum(np.maximum(-dh, 0.0))),
            "mean_ambient_c": float(np.mean(chunk["ambient_c"][w])),
            "hvac_share": float(np.mean(clim.on[w])),
            "energy_kwh": tz(pw),
            "traction_kwh": tz(np.maximum(pw, 0.0)),
            "regen_kwh": tz(np.maximum(-pw, 0.0)),
            "wheel_kwh": tz(flow.wheel_motor_w),
            "drivetrain_loss_kwh": tz(flow.drivetrain_loss_w),
            "aux_kwh": tz(aux_w),
            "hvac_kwh": tz(clim.hvac_w),
            "battery_loss_kwh": tz(el["current_a"] ** 2 * el["r_ohm"]),
            "chemical_kwh": tz(el["ocv_v"] * el["current_a"]),
            "friction_brake_kwh": tz(flow.friction_w),
            "road_load_kwh": tz(flow.wheel_w),
            "soc_start_pct": float(el["soc_pct"][w.start]),
            "soc_end_pct": float(el["soc_pct"][w.stop - 1]),
            "max_regen_kw": float(np.max(-pw[w])) / 1000.0,
            "driver": driver.name,
            "route": route.name,
            "congested": cyc.congested,
            "car_on_stops": cyc.n_car_on_stops,
        }
