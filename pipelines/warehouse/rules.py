"""Thresholds of the trip rule and the segment lengths (passed to the SQL as parameters)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

from pipelines.ingest.derive import MAX_INTEGRATE_GAP_S

__all__ = ["DEFAULT_RULES", "SEGMENT_MINUTES", "TripRules"]

#: Micro-trip block lengths, minutes (paper section 4.2).
SEGMENT_MINUTES: tuple[int, ...] = (2, 5, 10)


@dataclass(frozen=True)
class TripRules:
    """Trip detection thresholds; see ``sql/trips.sql`` and ``docs/warehouse.md`` for the rule.

    The defaults follow the simulator's documented rule (docs/simulator.md): moving means CAN speed
    above zero (true speeds are 0 or at least 0.2 km/h, so 0.1 separates them), and a session breaks
    where logged seconds are more than 600 s apart (injected logger lapses are at most 300 s; a parked
    car's logger sleeps at least 15 min). The standstill rule covers loggers that stay awake while
    parked, which the simulator never produces.

    Attributes:
        moving_kmh: a second is moving above this CAN speed, km/h.
        moving_gps_kmh: the same where the speed comes from GPS (position noise), km/h.
        standstill_s: a standstill of at least this many seconds without movement ends a trip, s.
        gap_s: a logger gap (time step) longer than this ends a trip, s.
        lapse_s: a time step longer than this counts as a lapse (quality evidence), s.
        min_distance_km: shorter candidates are not trips, km.
        min_moving_s: candidates with no more moving seconds than this are not trips, s.
        frame_shortfall: a second with fewer frames than this share of the trip's median frames per
            second counts its shortfall as dropped frames.
        on_power_kw: the car is on (its idle seconds before leaving and after arriving belong to the
            trip) where |battery power| is at least this, kW. A parked car draws nothing from the
            traction pack (the 12 V battery feeds the logger); an on car at least its auxiliaries
            (the simulated Leaf 0.35 kW, a real one 0.2-0.5 kW).
        on_current_a: the same by |battery current|, A (0.5 A is about 0.18 kW at 360 V), for sources
            whose power is missing on some rows.
        ingest_bridge_s: ingest integrates steps up to this long (and fills impossible values from
            their neighbours); longer steps up to ``gap_s`` are bridged by the trip SQL, s.
        soc_window_s: a bridged lapse's energy is its SOC loss times the energy per SOC percent of the
            logged steps within this many seconds either side, s.
        soc_calibration_pct: ... where those steps lost at least this much SOC, % (the Leaf reports
            0.1 % steps: 5 of them keep the ratio within about 2 %).
        max_kwh_per_soc_pct: a ratio above this is no pack's (a 200 kWh pack is 2 kWh per %); the
            trapezoid of the gap's ends is kept, kWh/%.
        endpoint_s: a trip's start and end place (position, raw altitude) are the means over its
            first and last this many seconds, where the car stands at the place, s.
        place_m: grid cell of a parking place, m (a car parks within a few tens of metres of its
            last spot; 150 m keeps a street's spots in one cell, rarely two streets).
        min_place_visits: a place's altitude is the mean of its visits' altitudes from this many
            visits on; below that a trip's net elevation falls back to the smoothed track.
        regen_cap_kw: regeneration is capped (near a full pack, a cold one) in the seconds where the
            BMS charge-power limit (``telemetry.charge_limit_kw``) is below this, kW.
    """

    moving_kmh: float = 0.1
    moving_gps_kmh: float = 2.0
    standstill_s: float = 900.0
    gap_s: float = 600.0
    lapse_s: float = 3.0
    min_distance_km: float = 0.1
    min_moving_s: float = 30.0
    frame_shortfall: float = 0.9
    on_power_kw: float = 0.2
    on_current_a: float = 0.5
    ingest_bridge_s: float = MAX_INTEGRATE_GAP_S
    soc_bridge_s: float = 3.0
    soc_window_s: float = 1800.0
    soc_calibration_pct: float = 0.5
    max_kwh_per_soc_pct: float = 2.0
    endpoint_s: float = 20.0
    place_m: float = 150.0
    min_place_visits: float = 5.0
    regen_cap_kw: float = 15.0

    def params(self) -> dict[str, float]:
        """The thresholds as SQL parameters (``$moving_kmh`` ...)."""
        return {k: float(v) for k, v in asdict(self).items()}


DEFAULT_RULES = TripRules()
