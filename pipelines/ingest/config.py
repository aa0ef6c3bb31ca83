"""``vehicle.toml``: optional per-vehicle settings in the landing folder."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from pipelines.can.decode import LEAF_DBC
from pipelines.ingest.errors import IngestError
from pipelines.ingest.formats.registry import DATA_FORMATS
from pipelines.layout import VEHICLE_CONFIG, VEHICLE_ID_RE

DEFAULT_DBC = LEAF_DBC
DEFAULT_TIMEZONE = "Europe/Brussels"
FORMATS = DATA_FORMATS  # what ``format`` may name: a data format of the registry
_KEYS = {"format", "dbc", "timezone", "model", "mass_kg"}


@dataclass(frozen=True)
class VehicleConfig:
    """Settings of one vehicle; every field but the id has a default."""

    vehicle_id: str
    format: str | None = None
    dbc: Path = DEFAULT_DBC
    timezone: str = DEFAULT_TIMEZONE
    model: str | None = None
    mass_kg: float | None = None

    @property
    def tz(self) -> ZoneInfo:
        """The time zone object of ``timezone``."""
        return ZoneInfo(self.timezone)


def read_vehicle_config(vehicle_dir: Path) -> VehicleConfig:
    """Read ``vehicle_dir/vehicle.toml`` (optional) into a :class:`VehicleConfig`.

    The vehicle id is the folder name. Raises :class:`IngestError` for an invalid id, a
    malformed file or invalid values, with a message naming the key and what is expected.
    """
    vehicle_dir = Path(vehicle_dir)
    vehicle_id = vehicle_dir.name
    if not VEHICLE_ID_RE.match(vehicle_id):
        raise IngestError(vehicle_id, "vehicle folder name must match [A-Za-z0-9_-]{1,64}")
    path = vehicle_dir / VEHICLE_CONFIG
    if not path.exists():
        return VehicleConfig(vehicle_id=vehicle_id)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise IngestError("vehicle.toml", f"not valid TOML ({exc})") from None
    unknown = set(data) - _KEYS
    if unknown:
        raise IngestError("vehicle.toml", f"unknown keys {sorted(unknown)}; expected some of {sorted(_KEYS)}")
    fmt = data.get("format")
    if fmt is not None and fmt not in FORMATS:
        raise IngestError("vehicle.toml", f"format {fmt!r} is not one of {', '.join(FORMATS)}")
    dbc = DEFAULT_DBC
    if "dbc" in data:
        dbc = (vehicle_dir / str(data["dbc"])).resolve()
        if not dbc.is_file():
            raise IngestError("vehicle.toml", f"dbc file {data['dbc']!r} not found in the vehicle folder")
    tz = str(data.get("timezone", DEFAULT_TIMEZONE))
    try:
        ZoneInfo(tz)
    except (ZoneInfoNotFoundError, ValueError):
        raise IngestError("vehicle.toml", f"timezone {tz!r} is not an IANA time zone name") from None
    mass = data.get("mass_kg")
    if mass is not None and (not isinstance(mass, int | float) or not 300 <= float(mass) <= 10_000):
        raise IngestError("vehicle.toml", f"mass_kg {mass!r} must be a number of kg (300-10000)")
    model = data.get("model")
    return VehicleConfig(
        vehicle_id=vehicle_id,
        format=fmt,
        dbc=dbc,
        timezone=tz,
        model=None if model is None else str(model),
        mass_kg=None if mass is None else float(mass),
    )
