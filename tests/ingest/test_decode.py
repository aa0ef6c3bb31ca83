"""Vectorised decoder against cantools' decode_message (the oracle) on random frames."""

from __future__ import annotations

import cantools
import numpy as np

from pipelines.can.crc import crc8_rows
from pipelines.can.decode import (
    LEAF_DBC,
    decode_message,
    load_signal_table,
    parse_dbc,
    stored_signal_table,
    stored_table_path,
    write_signal_table,
)


def test_decoder_matches_cantools_on_random_frames() -> None:
    db = cantools.database.load_file(str(LEAF_DBC))
    table = load_signal_table(LEAF_DBC)
    rng = np.random.default_rng(1)
    for fid, spec in table.items():
        data = rng.integers(0, 256, size=(300, 8), dtype=np.uint8)
        if spec.has_crc:
            data[:, 7] = crc8_rows(data, 7)
        ts = np.arange(300, dtype=np.int64) * 1_000_000  # 1 Hz: the counter rule does not apply
        out = decode_message(spec, ts, data)
        assert len(out.ts_us) == 300
        msg = db.get_message_by_frame_id(fid)
        for k in range(0, 300, 7):
            ref = msg.decode(bytes(data[k]), decode_choices=False, scaling=True)
            for name, val in out.signals.items():
                sig = spec.signals[[s.name for s in spec.signals].index(name)]
                raw = round((ref[name] - sig.offset) / sig.scale)
                if raw in sig.invalid_raw:
                    assert np.isnan(val[k])
                else:
                    assert abs(val[k] - ref[name]) < 1e-9, (hex(fid), name)


def test_crc_and_stuck_counter_and_sentinel_dropped() -> None:
    spec = load_signal_table(LEAF_DBC)[0x1DB]
    n = 100
    data = np.zeros((n, 8), dtype=np.uint8)
    data[:, 2] = 0xBE  # voltage raw 0x2F8 -> 380 V
    data[:, 6] = np.arange(n) % 4
    data[10, 2:4] = [0xFF, 0xC0]  # voltage 0x3FF: sentinel
    data[:, 7] = crc8_rows(data, 7)
    data[20, 7] ^= 0x01  # corrupt CRC
    data[31, 6] = data[30, 6]  # stuck counter at full rate
    data[31, 7] = crc8_rows(data[31:32], 7)[0]
    ts = np.arange(n, dtype=np.int64) * 10_000  # 100 Hz
    out = decode_message(spec, ts, data)
    assert out.dropped["bad_crc"] == 1
    assert out.dropped["stuck_counter"] == 1
    assert out.dropped["sentinel"] == 1
    assert len(out.ts_us) == n - 2
    v = out.signals["BatteryVoltage"]
    assert np.isnan(v).sum() == 1 and np.nanmax(v) == 380.0
    # at 1 Hz logging the same counter twice is normal: nothing dropped
    out1 = decode_message(spec, np.arange(n, dtype=np.int64) * 1_000_000, data)
    assert out1.dropped.get("stuck_counter", 0) == 0 and out1.dropped["bad_crc"] == 1


def test_stored_signal_table_is_cantools_parse_of_the_shipped_dbc(tmp_path) -> None:
    """The shipped parse of leaf.dbc is what cantools reads from it (rerun write_signal_table after
    an edit); a DBC whose bytes differ from the stored hash is parsed again, not read stale."""
    assert stored_signal_table(LEAF_DBC) == parse_dbc(LEAF_DBC)
    edited = tmp_path / "leaf.dbc"
    edited.write_bytes(LEAF_DBC.read_bytes())
    write_signal_table(edited)
    assert stored_table_path(edited).exists() and stored_signal_table(edited) == parse_dbc(LEAF_DBC)
    text = LEAF_DBC.read_text().replace("BatteryCurrent", "PackCurrent")
    edited.write_text(text)
    assert stored_signal_table(edited) is None
    assert "PackCurrent" in {s.name for m in load_signal_table(edited).values() for s in m.signals}
