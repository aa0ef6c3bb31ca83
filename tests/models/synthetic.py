"""Synthetic trips and segments from a known linear model, with known corruption.

Minutes are the building block: each minute gets regressors and energy from the *micro* truth
coefficients; 2/5/10-minute segments and trips are sums of minutes, so every table is consistent. At trip
level kinetic_pos = kinetic_neg (trips start and end at rest), so the hybrid truth for ``kinetic`` is the
mean of the micro truths. Errors: a per-trip error spread evenly over its minutes (so segment errors are
correlated within a trip) plus independent minute noise.

Labels: ``clean`` (possibly with benign, sub-threshold quality evidence), ``corrupt`` (energy or distance
wrong, with the evidence that explains it), ``genuine`` (a real but unusual trip: large error, no evidence).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipelines.models.terms import term_column

MICRO_TRUTH = {
    "constant": 0.12,
    "distance": 0.085,
    "aero": 5.5e-6,
    "aux": 0.18,
    "kinetic_pos": 2.0e-5,
    "kinetic_neg": -1.0e-5,
    "climb": 5.0e-3,
    "descent": -3.0e-3,
}
HYBRID_TRUTH = {
    "constant": MICRO_TRUTH["constant"],
    "distance": MICRO_TRUTH["distance"],
    "kinetic": (MICRO_TRUTH["kinetic_pos"] + MICRO_TRUTH["kinetic_neg"]) / 2,
    "aero": MICRO_TRUTH["aero"],
    "aux": MICRO_TRUTH["aux"],
    "climb": MICRO_TRUTH["climb"],
    "descent": MICRO_TRUTH["descent"],
}


@dataclass
class Synthetic:
    trips: pd.DataFrame
    segments: pd.DataFrame
    truth: dict[str, float] = field(default_factory=lambda: dict(HYBRID_TRUTH))


def make_synthetic(
    n_trips: int = 600,
    *,
    seed: int = 0,
    vehicles: tuple[str, ...] = ("leaf01", "leaf02"),
    years: tuple[int, ...] = (2013, 2014),
    sigma_trip: float = 0.12,
    sigma_minute: float = 0.01,
    corrupt_share: float = 0.04,
    genuine_share: float = 0.02,
    constant_per: str = "trip",
) -> Synthetic:
    """Generate trips and segments.

    ``constant_per="trip"``: the intercept is paid once per trip (warm-up, in its first minute), which the
    trip models specify correctly. ``"segment"``: once per 2-minute block, which ``micro_2min`` specifies
    correctly (trip-level truth then has a constant per segment).
    """
    rng = np.random.default_rng(seed)
    n = n_trips
    kind = rng.choice(["urban", "rural", "highway"], size=n, p=[0.5, 0.3, 0.2])
    v_mean = np.select([kind == "urban", kind == "rural"], [25.0, 55.0], 100.0)
    cmf_kmh = np.select([kind == "urban", kind == "rural"], [9000.0, 4000.0], 1500.0)
    minutes = rng.integers(4, 50, size=n)
    grade = rng.choice([0.01, 0.04], size=n, p=[0.8, 0.2])
    year = rng.choice(years, size=n)
    doy = rng.integers(0, 365, size=n)
    date = pd.to_datetime([f"{y}-01-01" for y in year]) + pd.to_timedelta(doy, unit="D")
    ambient = 11 - 8 * np.cos(2 * np.pi * (doy - 15) / 365) + rng.normal(0, 3, n)
    hvac_share = np.where((np.abs(20 - ambient) > 5) & (rng.random(n) < 0.8), rng.uniform(0.3, 1.0, n), 0.0)
    vehicle = rng.choice(vehicles, size=n)
    start = date + pd.to_timedelta(rng.integers(6 * 3600, 20 * 3600, size=n), unit="s")
    trip_id = [
        f"{v}:{s.strftime('%Y%m%dT%H%M%SZ')}:{i}" for i, (v, s) in enumerate(zip(vehicle, start, strict=True))
    ]

    # --- minutes
    t_idx = np.repeat(np.arange(n), minutes)
    m_idx = np.concatenate([np.arange(k) for k in minutes])
    m = len(t_idx)
    v = np.clip(v_mean[t_idx] * (1 + 0.3 * rng.standard_normal(m)), 3, 130)
    dist = v / 60.0
    aero = v**2 * dist * (1 + 0.15 * rng.random(m))
    kpos = cmf_kmh[t_idx] * dist * rng.uniform(0.3, 1.7, m)
    kneg = cmf_kmh[t_idx] * dist * rng.uniform(0.3, 1.7, m)
    # Trips start and end at rest: positive and negative v² steps balance over the trip.
    kneg *= (pd.Series(kpos).groupby(t_idx).sum() / pd.Series(kneg).groupby(t_idx).sum()).to_numpy()[t_idx]
    climb = rng.exponential(grade[t_idx] * dist * 1000 * 0.5)
    descent = rng.exponential(grade[t_idx] * dist * 1000 * 0.5)
    aux = np.abs(20 - ambient[t_idx]) * hvac_share[t_idx] / 60.0
    x = {"distance": dist, "aero": aero, "aux": aux, "kinetic_pos": kpos, "kinetic_neg": kneg}
    x |= {"climb": climb, "descent": descent}
    energy = sum(MICRO_TRUTH[k] * x[k] for k in x)
    if constant_per == "trip":
        energy = energy + MICRO_TRUTH["constant"] * (m_idx == 0)
    else:
        energy = energy + MICRO_TRUTH["constant"] * (m_idx % 2 == 0)
    u = rng.normal(0, sigma_trip, n)
    energy = energy + u[t_idx] / minutes[t_idx] + rng.normal(0, sigma_minute, m)

    # --- labels and corruption (applied to the minutes so segments and trips agree)
    order = rng.permutation(n)
    n_bad, n_gen = round(corrupt_share * n), round(genuine_share * n)
    label = np.array(["clean"] * n, dtype=object)
    label[order[:n_bad]] = "corrupt"
    label[order[n_bad : n_bad + n_gen]] = "genuine"
    corruption = np.array([""] * n, dtype=object)
    corruption[order[:n_bad]] = rng.choice(["lapse", "jump", "spike", "integration"], size=n_bad)

    trip_energy_clean = pd.Series(energy).groupby(t_idx).sum().to_numpy()
    # Corruption effects at trip level, distributed over the trip's minutes proportionally.
    e_add = np.zeros(n)
    d_add = np.zeros(n)  # km added to the trip by the defect
    a_add = np.zeros(n)  # (km/h)²·km added to Σv²Δs by the defect
    v_trip = pd.Series(v).groupby(t_idx).mean().to_numpy()
    for i in np.flatnonzero(label == "corrupt"):
        e = trip_energy_clean[i]
        if corruption[i] == "lapse":  # energy lost while the logger was silent
            e_add[i] = -max(0.45 * e, 0.8)
        elif corruption[i] == "jump":  # position jumps to a bad fix and back: phantom kilometres
            d_add[i] = rng.uniform(6.0, 15.0)
            a_add[i] = d_add[i] * v_trip[i] ** 2
        elif corruption[i] == "spike":  # 10-30 s at an absurd 250-300 km/h
            secs, vs = rng.uniform(10, 30), rng.uniform(250, 300)
            d_add[i] = vs * secs / 3600
            a_add[i] = vs**2 * d_add[i] * 6
        else:  # integration error: energy does not match the SOC drop
            e_add[i] = max(0.8 * e, 1.5)
    for i in np.flatnonzero(label == "genuine"):  # heavy load, headwind, a long warm-up: real extra energy
        e_add[i] = rng.choice([-1, 1]) * max(0.4 * trip_energy_clean[i], 0.8)
    # What the SOC drop sees: the energy really drawn (genuine effects included, measurement errors not).
    soc_energy = trip_energy_clean + np.where(label == "genuine", e_add, 0.0)
    # Spread the trip-level effects over the trip's minutes evenly (segments and trips stay consistent).
    energy = energy + e_add[t_idx] / minutes[t_idx]
    dist = dist + d_add[t_idx] / minutes[t_idx]
    aero = aero + a_add[t_idx] / minutes[t_idx]

    minutes_df = pd.DataFrame(
        {
            "t": t_idx,
            "minute": m_idx,
            "distance_km": dist,
            "aero": aero,
            "aux": aux,
            "kinetic_pos": kpos,
            "kinetic_neg": kneg,
            "climb_m": climb,
            "descent_m": descent,
            "energy_kwh": energy,
        }
    )
    minutes_df["kinetic"] = minutes_df["kinetic_pos"] + minutes_df["kinetic_neg"]
    additive = ["distance_km", "aero", "aux", "kinetic", "kinetic_pos", "kinetic_neg", "climb_m", "descent_m"]
    additive += ["energy_kwh"]

    trips = minutes_df.groupby("t")[additive].sum().reset_index(drop=True)
    duration_h = minutes / 60.0
    regen = 0.12 * trips["kinetic_neg"] * 1e-5 + 0.3 * trips["descent_m"] * 3e-3
    trips = trips.assign(
        trip_id=trip_id,
        vehicle_id=vehicle,
        date=date.date,
        start_ts=start,
        end_ts=start + pd.to_timedelta(minutes * 60, unit="s"),
        n_samples=minutes * 60,
        duration_h=duration_h,
        mean_speed_kmh=trips["distance_km"] / duration_h,
        aero_macro=(trips["distance_km"] / duration_h) ** 2 * trips["distance_km"],
        cmf=trips["kinetic"] / trips["distance_km"] / 12960.0,
        mean_ambient_c=ambient,
        hvac_share=hvac_share,
        traction_kwh=trips["energy_kwh"] + regen,
        regen_kwh=regen,
        soc_start_pct=90.0,
        soc_end_pct=90.0 - soc_energy / 21.0 * 100 + rng.normal(0, 0.3, n),
        speed_source="gps",  # as in the paper: speed and distance from GPS positions
        lapse_count=0,
        longest_lapse_s=0.0,
        gps_loss_s=0,
        position_jumps=0,
        speed_spikes=0,
        dropped_frames=0,
        label=label,
        corruption=corruption,
        year=year,
    )
    trips["regen_share"] = trips["regen_kwh"] / trips["traction_kwh"]
    # Benign evidence on clean and genuine trips: short lapses, brief GPS loss, a few bad frames.
    benign = (label != "corrupt") & (rng.random(n) < 0.4)
    trips.loc[benign, "lapse_count"] = rng.integers(1, 6, benign.sum())
    trips.loc[benign, "longest_lapse_s"] = rng.uniform(3.5, 8.0, benign.sum())
    trips.loc[benign, "gps_loss_s"] = rng.integers(0, 20, benign.sum())
    trips.loc[benign, "dropped_frames"] = rng.integers(0, 200, benign.sum())
    # The evidence each corruption leaves in the data.
    c = pd.Series(corruption)
    lapse = (c == "lapse").to_numpy()
    trips.loc[lapse, "lapse_count"] = rng.integers(1, 4, lapse.sum())
    trips.loc[lapse, "longest_lapse_s"] = rng.uniform(30, 300, lapse.sum())
    jump = (c == "jump").to_numpy()
    trips.loc[jump, "position_jumps"] = rng.integers(1, 4, jump.sum())
    trips.loc[jump, "gps_loss_s"] = rng.integers(30, 200, jump.sum())
    spike = (c == "spike").to_numpy()
    trips.loc[spike, "speed_spikes"] = rng.integers(1, 10, spike.sum())
    # "integration" leaves only the mismatch with the SOC drop (energy_vs_soc).

    segments = []
    for minutes_per in (2, 5, 10):
        g = minutes_df.assign(segment_index=minutes_df["minute"] // minutes_per)
        s = g.groupby(["t", "segment_index"])
        seg = s[additive].sum()
        seg["n_minutes"] = s.size()
        seg = seg.reset_index()
        seg["segment_minutes"] = minutes_per
        seg["partial"] = seg["n_minutes"] < minutes_per
        seg["duration_h"] = seg["n_minutes"] / 60.0
        segments.append(seg)
    segments = pd.concat(segments, ignore_index=True)
    segments["trip_id"] = np.asarray(trip_id, dtype=object)[segments["t"]]
    segments["vehicle_id"] = vehicle[segments["t"]]
    segments["date"] = np.asarray(date.date)[segments["t"]]
    segments["cmf"] = segments["kinetic"] / segments["distance_km"] / 12960.0
    segments = segments.drop(columns=["t", "n_minutes"])
    truth = dict(HYBRID_TRUTH)
    return Synthetic(trips=trips.drop(columns=[]), segments=segments, truth=truth)


# The extended model's truth (trip level): the hybrid's terms plus a base load per hour, a warm-up per
# ln(1 + park hours) of heating or cooling, the energy lost when regeneration is capped, heating and
# cooling per °C·h (less per degree below 5 °C, where a PTC heater runs at its limit: a negative
# ``heating_cold``), and the net elevation at m·g/3.6e6 (1700 kg) with a small loss per metre of hills.
EXTENDED_TRUTH = {
    "constant": 0.05,
    "distance": 0.03,
    "kinetic": 7.0e-6,
    "aero": 8.0e-6,
    "duration": 0.6,
    "warmup_heat": 0.12,
    "warmup_cool": 0.08,
    "regen_cap": 2.0e-6,
    "heating": 0.16,
    "heating_cold": -0.08,
    "cooling": 0.10,
    "net_elevation": 1700 * 9.81 / 3.6e6,
    "hilliness": 2.0e-4,
}
EXTENDED_COLUMNS = {t: term_column("extended", t) for t in EXTENDED_TRUTH if t != "constant"}
# Variance of a trip's error, kWh²: per trip, per km, and per unit of capped regeneration.
EXTENDED_VAR = {"constant": 0.002, "distance_km": 0.002, "regen_cap": 2.0e-8}


def extended_trips(n: int, seed: int, *, regen_logged: bool = True, climate: bool = True) -> pd.DataFrame:
    """Trips of the extended model's known truth (:data:`EXTENDED_TRUTH`), errors heteroskedastic.

    The inputs are built from raw quantities the way ``sql/regressors.sql`` builds them (park time,
    ambient, HVAC share, the share of the trip with regeneration capped). ``regen_logged=False``: no
    charge limit and no SOC (the share is 0, as on the TUM i3 logs); ``climate=False``: the climate is
    never on (no heating, cooling or warm-up in the data).
    """
    rng = np.random.default_rng(seed)
    km = rng.gamma(1.6, 9.0, n).clip(0.5, 90)
    speed = rng.uniform(20, 95, n)
    driving = km / speed
    hours = driving + rng.uniform(0, 0.05, n)
    year = rng.choice([2013, 2014], n)
    doy = rng.integers(0, 365, n)
    date = pd.to_datetime([f"{y}-01-01" for y in year]) + pd.to_timedelta(doy, unit="D")
    ambient = 11 - 9 * np.cos(2 * np.pi * (doy - 15) / 365) + rng.normal(0, 4, n)
    hvac = np.where(rng.random(n) < 0.7, rng.uniform(0.5, 1.0, n), 0.0) if climate else np.zeros(n)
    park = rng.choice([0.5, 2.0, 9.0, 14.0, 60.0], n) * rng.uniform(0.7, 1.3, n)
    soak = np.log1p(park)
    kinetic = km * rng.uniform(1500, 9000, n)
    cap_share = rng.choice([0.0, 0.3, 1.0], n, p=[0.5, 0.2, 0.3]) if regen_logged else np.zeros(n)
    climb = km * rng.uniform(0, 12, n)
    net = rng.normal(0, 25, n)
    descent = np.clip(climb - net, 0, None)
    climb = descent + net
    x = {
        "distance_km": km,
        "kinetic": kinetic,
        "aero": km * (speed * rng.uniform(0.9, 1.3, n)) ** 2,
        "duration_h": hours,
        "warmup_heat": soak * hvac * (ambient < 20),
        "warmup_cool": soak * hvac * (ambient >= 20),
        "regen_cap": kinetic * cap_share,
        "heating": np.maximum(20 - ambient, 0) * hvac * hours,
        "heating_cold": np.maximum(5 - ambient, 0) * hvac * hours,
        "cooling": np.maximum(ambient - 20, 0) * hvac * hours,
        "net_elevation_m": climb - descent,
        "hilliness_m": climb + descent,
    }
    mean = EXTENDED_TRUTH["constant"] + sum(EXTENDED_TRUTH[t] * x[c] for t, c in EXTENDED_COLUMNS.items())
    var = sum(v * (1.0 if k == "constant" else x[k]) for k, v in EXTENDED_VAR.items())
    aux = np.abs(20 - ambient) * hvac * hours
    return pd.DataFrame(
        {
            "trip_id": [f"x:{i}" for i in range(n)],
            "vehicle_id": "x",
            "date": date.date,
            "year": year,
            "driving_h": driving,
            "mean_ambient_c": ambient,
            "hvac_share": hvac,
            "park_h": park,
            "regen_cap_share": cap_share,
            "aux": aux,
            "warmup": soak * np.abs(20 - ambient) * hvac,
            "climb_m": climb,
            "descent_m": descent,
            "energy_kwh": mean + rng.normal(0, 1, n) * np.sqrt(var),
            **x,
        }
    )
