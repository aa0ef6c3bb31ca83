"""CRC-8 of the Nissan Leaf EV-CAN (polynomial 0x85, init 0, no reflection, no final xor).

The checksum covers every payload byte but the last and is stored in the last byte
(messages 0x1DB, 0x1DC, 0x55B, ...). Vectorised over whole columns of frames because a
day at bus rate is tens of millions of frames.
"""

from __future__ import annotations

import numpy as np

POLY = 0x85


def _table(poly: int = POLY) -> np.ndarray:
    table = np.zeros(256, dtype=np.uint8)
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table[byte] = crc
    return table


CRC8_TABLE = _table()


def crc8(data: bytes) -> int:
    """CRC-8 of one byte string (the scalar form, for tests and single frames)."""
    crc = 0
    for b in data:
        crc = int(CRC8_TABLE[crc ^ b])
    return crc


def crc8_rows(payload: np.ndarray, n_bytes: int = 7) -> np.ndarray:
    """CRC-8 over the first ``n_bytes`` columns of an (N, >=n_bytes) uint8 array, one per row."""
    crc = np.zeros(payload.shape[0], dtype=np.uint8)
    for i in range(n_bytes):
        crc = CRC8_TABLE[crc ^ payload[:, i]]
    return crc
