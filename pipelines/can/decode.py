"""Vectorised CAN frame decoding from a DBC's signal definitions.

A day at bus rate is millions of frames, so signals are extracted over whole columns: the
8-byte payloads are viewed as one big-endian and one little-endian 64-bit integer per frame and
each signal is a shift and a mask (cantools' ``decode_message`` is the per-frame oracle in the tests).

Validity rules taken from the DBC:
- a signal named ``CRC`` of 8 bits at bit 56 is a CRC-8 (``crc.py``) over bytes 0..6;
- a signal named ``RollingCounter`` must change from frame to frame at full rate;
- a value description named ``Invalid`` (``VAL_ ... 1023 "Invalid"``) is a null sentinel.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from pipelines.can.crc import crc8_rows

LEAF_DBC = Path(__file__).resolve().parent / "leaf.dbc"
_INVALID_NAMES = {"invalid", "sna", "not available", "error"}
# Above this frame rate of a counter-carrying message the counter must advance (at 1 Hz logging the
# kept frames are ~100 apart on the bus and the counter says nothing).
FULL_RATE_MAX_DT_S = 0.05


@dataclass(frozen=True)
class SignalSpec:
    """Bit layout and scaling of one signal (DBC semantics)."""

    name: str
    start: int
    length: int
    big_endian: bool
    signed: bool
    scale: float
    offset: float
    invalid_raw: tuple[int, ...] = ()

    @property
    def shift(self) -> int:
        """Right shift of the signal's LSB in the big-/little-endian 64-bit payload integer."""
        if self.big_endian:
            # DBC Motorola start = MSB in "sawtooth" numbering: byte start//8, bit start%8.
            msb = 8 * (7 - self.start // 8) + self.start % 8
            return msb - self.length + 1
        return self.start


@dataclass(frozen=True)
class MessageSpec:
    """One message: id, length and its signals."""

    frame_id: int
    name: str
    length: int
    signals: tuple[SignalSpec, ...]
    has_crc: bool = False
    counter: str | None = None


@dataclass
class DecodedMessage:
    """Decoded frames of one message id: time and one float64 column per signal (NaN = null)."""

    frame_id: int
    name: str
    ts_us: np.ndarray
    signals: dict[str, np.ndarray]
    dropped: dict[str, int] = field(default_factory=dict)


@lru_cache(maxsize=8)
def load_signal_table(dbc_path: Path = LEAF_DBC) -> dict[int, MessageSpec]:
    """The table the vectorised decoder uses: from the DBC's stored parse when its bytes are the ones
    it was made from (:func:`write_signal_table`), else parsed with cantools (:func:`parse_dbc`).

    Why stored: importing cantools costs 1-3 s (it pulls in python-can, asammdf and sympy) against
    10 ms for the parse, and every process that builds a vehicle-day paid it, once a day for one
    day's data. A DBC edited since, or a vehicle's own, is parsed as before.
    """
    stored = stored_signal_table(Path(dbc_path))
    return stored if stored is not None else parse_dbc(dbc_path)


def stored_table_path(dbc_path: Path) -> Path:
    """Where :func:`write_signal_table` keeps a DBC's parse: beside it, ``<name>.table.json``."""
    return dbc_path.with_name(dbc_path.name + ".table.json")


def write_signal_table(dbc_path: Path = LEAF_DBC) -> Path:
    """Store the cantools parse of ``dbc_path`` with the SHA-256 of its bytes, for
    :func:`load_signal_table` (rerun after editing the DBC; a test checks the shipped one)."""
    from pipelines.storage import atomic_write_text

    table = parse_dbc(dbc_path)
    doc = {
        "dbc_sha256": hashlib.sha256(Path(dbc_path).read_bytes()).hexdigest(),
        "messages": [asdict(spec) for spec in table.values()],
    }
    return atomic_write_text(stored_table_path(Path(dbc_path)), json.dumps(doc, indent=1) + "\n")


def stored_signal_table(dbc_path: Path) -> dict[int, MessageSpec] | None:
    """The table :func:`write_signal_table` stored for these very DBC bytes, else None."""
    path = stored_table_path(dbc_path)
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    if doc.get("dbc_sha256") != hashlib.sha256(dbc_path.read_bytes()).hexdigest():
        return None
    table = {}
    for m in doc["messages"]:
        signals = tuple(SignalSpec(**{**s, "invalid_raw": tuple(s["invalid_raw"])}) for s in m["signals"])
        table[m["frame_id"]] = MessageSpec(**{**m, "signals": signals})
    return table


def parse_dbc(dbc_path: Path = LEAF_DBC) -> dict[int, MessageSpec]:
    """Parse a DBC with cantools into the table the vectorised decoder uses."""
    # Imported here: cantools pulls in python-can and asammdf (about 2 s), which every process that
    # loads the Dagster definitions (the UI's code server, each step of a multiprocess run, the sensor's
    # ticks) would pay without decoding a frame.
    import cantools

    db = cantools.database.load_file(str(dbc_path))
    table: dict[int, MessageSpec] = {}
    for msg in db.messages:
        sigs = []
        for s in msg.signals:
            invalid = tuple(
                int(raw) for raw, label in (s.choices or {}).items() if str(label).lower() in _INVALID_NAMES
            )
            sigs.append(
                SignalSpec(
                    name=s.name,
                    start=s.start,
                    length=s.length,
                    big_endian=s.byte_order == "big_endian",
                    signed=s.is_signed,
                    scale=float(s.scale),
                    offset=float(s.offset),
                    invalid_raw=invalid,
                )
            )
        names = {s.name: s for s in sigs}
        crc = names.get("CRC")
        table[msg.frame_id] = MessageSpec(
            frame_id=msg.frame_id,
            name=msg.name,
            length=msg.length,
            signals=tuple(sigs),
            has_crc=crc is not None and crc.start == 56 and crc.length == 8 and not crc.big_endian,
            counter="RollingCounter" if "RollingCounter" in names else None,
        )
    return table


def extract_raw(be: np.ndarray, le: np.ndarray, spec: SignalSpec) -> np.ndarray:
    """Raw integer values of one signal from the payloads as 64-bit integers (int64 out)."""
    word = be if spec.big_endian else le
    mask = np.uint64((1 << spec.length) - 1)
    raw = ((word >> np.uint64(spec.shift)) & mask).astype(np.int64)
    if spec.signed:
        raw = np.where(raw >= (1 << (spec.length - 1)), raw - (1 << spec.length), raw)
    return raw


def payload_words(payload: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Big- and little-endian uint64 views of an (N, 8) uint8 payload array."""
    p = np.ascontiguousarray(payload, dtype=np.uint8)
    return p.view(">u8").ravel().astype(np.uint64), p.view("<u8").ravel()


def decode_signals(
    spec: MessageSpec, be: np.ndarray, le: np.ndarray
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Physical values of every data signal of a message from its payload words (see
    :func:`payload_words`): ``raw * factor + offset`` of the (sign-extended) raw field, NaN where the
    raw value is one of the DBC's ``Invalid`` sentinels.

    Returns the values by signal name (CRC and rolling counter are checks, not data, and left out)
    and, per frame, how many of its values were sentinels. The one place the DBC's scaling rule is
    applied: the whole-day decoder and the streamed one must give the same numbers.
    """
    signals: dict[str, np.ndarray] = {}
    sentinel = np.zeros(len(be), dtype=np.int64)
    for s in spec.signals:
        if s.name in ("CRC", spec.counter):
            continue
        raw = extract_raw(be, le, s)
        val = raw * s.scale + s.offset
        if s.invalid_raw:
            bad = np.isin(raw, s.invalid_raw)
            sentinel += bad
            val[bad] = np.nan
        signals[s.name] = val
    return signals, sentinel


def decode_message(
    spec: MessageSpec, ts_us: np.ndarray, payload: np.ndarray, dlc: np.ndarray | None = None
) -> DecodedMessage:
    """Decode all frames of one message id (frames sorted by time, duplicates already removed).

    Drops frames that are too short, fail the CRC, or (at full rate) repeat the previous
    rolling counter; nulls sentinel values. ``dropped`` counts each reason
    (``bad_dlc``, ``bad_crc``, ``stuck_counter``; ``sentinel`` counts nulled values).
    """
    keep = np.ones(len(ts_us), dtype=bool)
    dropped: dict[str, int] = {}
    if dlc is not None:
        short = dlc < spec.length
        dropped["bad_dlc"] = int(short.sum())
        keep &= ~short
    if spec.has_crc:
        bad = crc8_rows(payload, 7) != payload[:, 7]
        bad &= keep
        dropped["bad_crc"] = int(bad.sum())
        keep &= ~bad
    ts_us, payload = ts_us[keep], payload[keep]
    be, le = payload_words(payload)
    if spec.counter is not None and len(ts_us) > 2:
        cspec = next(s for s in spec.signals if s.name == spec.counter)
        ctr = extract_raw(be, le, cspec)
        dt = np.diff(ts_us)
        if np.median(dt) <= FULL_RATE_MAX_DT_S * 1e6:
            # A frame repeating its predecessor's counter within a short time is frozen data.
            stuck = np.r_[False, (ctr[1:] == ctr[:-1]) & (dt < 0.5e6)]
            dropped["stuck_counter"] = int(stuck.sum())
            ts_us, be, le = ts_us[~stuck], be[~stuck], le[~stuck]
    signals, sentinel = decode_signals(spec, be, le)
    dropped["sentinel"] = int(sentinel.sum())
    return DecodedMessage(spec.frame_id, spec.name, ts_us, signals, dropped)
