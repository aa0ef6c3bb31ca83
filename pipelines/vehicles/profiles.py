"""Vehicle profiles: each supported car's mass, battery and power limits, and the bounds they imply.

The one place these facts live. A vehicle's profile is chosen by ``vehicle.toml`` ``model`` (any
spelling :func:`profile_for_model` recognises), else recognised from the data (:func:`recognise`:
the Leaf Spy pack capacity, the TUM format), else :data:`UNKNOWN`: generous physical bounds that fit
any road car, never the 2012 Leaf's. Ingest nulls and flags values outside the profile's bounds
(``pipelines.ingest.quality``); the later stages take a vehicle's mass from its profile when
``vehicle.toml`` names none.

Numbers: manufacturers' data sheets (kerb mass + 80 kg driver and logger = "as driven"; motor power at
the shaft; DC fast-charge peak), the Leaf's pack from ``../shared/docs/leaf-physics.md`` (96 cells in
series, ~300 V empty, 392-395 V full) and the i3's 96-cell pack (~260-398 V). ``max_discharge_kw`` is
battery power: the motor's shaft power over ~90 % motor and inverter efficiency, plus the auxiliaries.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# The paper's 2012 Nissan Leaf as driven (kerb weight plus driver and logger; docs/models.md).
PAPER_MASS_KG = 1700.0
# Bounds are the physical limits with this much headroom: a bound flags an impossible value (a sensor
# glitch, a sentinel), not a hard acceleration or a rating exceeded for a second. 2x: the simulator's
# 2012 Leaf peaks at 166 kW / 512 A (bench: its two years), above the 80 kW motor's ~90 kW, and the
# real TUM i3 at 139 kW / 404 A against its 125 kW motor's ~147 kW; neither is a glitch to null.
HEADROOM = 2.0


@dataclass(frozen=True)
class VehicleProfile:
    """One car: mass, battery and power limits (battery side, + = discharge)."""

    name: str
    description: str
    mass_kg: float  # as driven
    capacity_kwh: float  # usable, new
    pack_v_min: float  # empty, under load
    pack_v_max: float  # full charge
    max_discharge_kw: float  # battery power at full motor power, with auxiliaries
    max_charge_kw: float  # the larger of peak regen and peak DC charge, at the battery
    top_speed_kmh: float
    reverse_kmh: float = 40.0  # signed speeds are valid down to -reverse_kmh (reversing)

    @property
    def voltage_bounds(self) -> tuple[float, float]:
        return (self.pack_v_min * 0.7, self.pack_v_max * 1.06)  # a sag under load reaches ~0.75 x empty

    @property
    def power_bounds_kw(self) -> tuple[float, float]:
        return (-self.max_charge_kw * HEADROOM, self.max_discharge_kw * HEADROOM)

    @property
    def current_bounds_a(self) -> tuple[float, float]:
        lo, hi = self.power_bounds_kw
        return (lo * 1000 / self.pack_v_min, hi * 1000 / self.pack_v_min)

    @property
    def speed_bounds_kmh(self) -> tuple[float, float]:
        return (-self.reverse_kmh, self.top_speed_kmh * 1.15)


# name | description | mass kg as driven | usable kWh | pack V empty, full | max discharge kW | max charge kW | top km/h
_TABLE = """
leaf_ze0_24  | Nissan Leaf 2011-12 (ZE0) 24 kWh, 80 kW      | 1700 | 21.3 | 300 395 |  90 |  50 | 145
leaf_aze0_24 | Nissan Leaf 2013-17 (AZE0) 24 kWh, 80 kW     | 1575 | 21.3 | 300 395 |  90 |  50 | 145
leaf_aze0_30 | Nissan Leaf 2016-17 (AZE0) 30 kWh, 80 kW     | 1595 | 27.0 | 300 395 |  90 |  50 | 145
leaf_ze1_40  | Nissan Leaf 2018+ (ZE1) 40 kWh, 110 kW       | 1660 | 37.0 | 300 395 | 125 |  50 | 150
leaf_ze1_62  | Nissan Leaf e+ 2019+ (ZE1) 62 kWh, 160 kW    | 1830 | 59.0 | 300 395 | 178 | 100 | 157
i3_60ah      | BMW i3 2013-16 60 Ah (22 kWh), 125 kW        | 1275 | 18.8 | 259 398 | 147 |  50 | 150
i3_94ah      | BMW i3 2016-18 94 Ah (33 kWh), 125 kW        | 1325 | 27.2 | 259 398 | 147 |  50 | 150
i3_120ah     | BMW i3 2019+ 120 Ah (42 kWh), 125-135 kW     | 1425 | 37.9 | 259 398 | 158 |  50 | 160
unknown      | an unrecognised car: generous physical bounds | 1700 |  0.0 | 100 950 | 600 | 400 | 300
"""
# ``unknown``: any road car, 800 V platforms and 500 kW motors included; only the impossible is flagged.
# Its mass (and the 2012 Leaf's) is the paper's as driven, PAPER_MASS_KG.


def _profile(row: str) -> VehicleProfile:
    name, description, mass, kwh, volts, discharge, charge, top = (c.strip() for c in row.split("|"))
    v_min, v_max = (float(x) for x in volts.split())
    return VehicleProfile(name, description, float(mass), float(kwh), v_min, v_max, float(discharge),
                          float(charge), float(top))  # fmt: skip


PROFILES: dict[str, VehicleProfile] = {p.name: p for p in (_profile(r) for r in _TABLE.strip().splitlines())}
assert PROFILES["leaf_ze0_24"].mass_kg == PAPER_MASS_KG == PROFILES["unknown"].mass_kg
UNKNOWN = PROFILES["unknown"]

# vehicle.toml ``model`` spellings: the first pattern that matches names the profile.
_MODEL_PATTERNS: list[tuple[re.Pattern[str], str]] = [
    (re.compile(p, re.IGNORECASE), name)
    for p, name in (
        (r"e\+|e_?plus|62", "leaf_ze1_62"),
        (r"ze1|40|201[89]|202\d", "leaf_ze1_40"),
        (r"leaf.*30|aze0.*30|30.*kwh", "leaf_aze0_30"),
        (r"aze0|201[3-7]", "leaf_aze0_24"),
        (r"ze0|leaf|201[12]", "leaf_ze0_24"),
        (r"i3.*120|120\s*ah|42\s*kwh", "i3_120ah"),
        (r"i3.*94|94\s*ah|33\s*kwh", "i3_94ah"),
        (r"i3", "i3_60ah"),
    )
]
_I3_FIRST = re.compile(r"i3|bmw", re.IGNORECASE)


def profile_for_model(model: str | None) -> VehicleProfile | None:
    """The profile a ``vehicle.toml`` ``model`` names (a profile name or a spelling such as
    ``nissan_leaf_2012``, ``Leaf e+``, ``BMW i3 94Ah``); None when it names none we know."""
    if not model:
        return None
    if model in PROFILES:
        return PROFILES[model]
    patterns = _MODEL_PATTERNS
    if _I3_FIRST.search(model):  # "BMW i3 2019" is an i3, not a 2019 Leaf
        patterns = [p for p in _MODEL_PATTERNS if p[1].startswith("i3")]
    return next((PROFILES[name] for pattern, name in patterns if pattern.search(model)), None)


def recognise(source: str | None, pack_ah: float | None = None) -> VehicleProfile | None:
    """The profile the data itself shows: TUM's published trips are a 60 Ah i3 (its SOURCE.md); a Leaf
    Spy log's nominal pack capacity (``AHr`` over ``SOH``) tells the Leaf's battery (new: ~66 Ah for
    24 kWh, ~82 for 30, ~115 for 40, ~176 for 62). None when the data says nothing."""
    if source == "tum_i3":
        return PROFILES["i3_60ah"]
    if source == "leafspy" and pack_ah is not None and pack_ah > 0:
        if pack_ah < 74:
            return PROFILES["leaf_aze0_24"]
        if pack_ah < 98:
            return PROFILES["leaf_aze0_30"]
        if pack_ah < 145:
            return PROFILES["leaf_ze1_40"]
        return PROFILES["leaf_ze1_62"]
    return None


def resolve(
    model: str | None, source: str | None = None, pack_ah: float | None = None
) -> tuple[VehicleProfile, str]:
    """The profile of a vehicle-day and where it came from: ``vehicle.toml``, ``data`` or ``default``."""
    named = profile_for_model(model)
    if named is not None:
        return named, "vehicle.toml"
    seen = recognise(source, pack_ah)
    if seen is not None:
        return seen, "data"
    return UNKNOWN, "default"
