"""A second Leaf full-rate candump -L generator, written apart from the fast path it checks.

``bench_ingest.py``'s own generator writes one interface, one id width and 8-byte payloads, so
every line of its logs has the same 46 bytes. This one writes what a real logger on a Leaf can
record instead: the EV bus and the car bus on two interfaces (plus a diagnostic interface with
29-bit ids), about 40 ids at other rates, payloads of 0 to 8 bytes, timing jitter, and optionally
CAN FD lines and classic lines of FD length, so lines of a dozen widths interleave in time. It can
log at full bus rate or at 1 Hz. Its truth is each frame's physical value (current + = discharge,
voltage, SOC, CAN speed), so a reader's 1 Hz table can be checked against it.

Vectorised (numpy): a 2-hour full-rate log (about 8 M frames) is written in about a minute.

    .venv/bin/python bench/leafgen_mixed.py /tmp/mixed2h.log.gz --hours 2
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from isal import igzip

_HEX = np.frombuffer(b"0123456789ABCDEF", dtype=np.uint8)
DBC_IDS = (0x1DB, 0x1DC, 0x55B, 0x5BC, 0x54C, 0x54F, 0x284, 0x5C5)  # the messages the reader decodes


def crc8_85(data: np.ndarray) -> np.ndarray:
    """CRC-8, polynomial 0x85, init 0, over the columns of ``data`` (n, k): written here, not imported,
    so the generator stays independent of the reader."""
    table = np.zeros(256, np.uint8)
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ 0x85) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table[b] = c
    crc = np.zeros(len(data), np.uint8)
    for j in range(data.shape[1]):
        crc = table[crc ^ data[:, j]]
    return crc


@dataclass(frozen=True)
class Stream:
    """One periodic message on one interface: id, rate (Hz), payload length, 29-bit id or not."""

    iface: str
    can_id: int
    rate: float
    dlc: int = 8
    extended: bool = False


# The EV bus on can1 (not can0), the car bus on can0, a diagnostic logger on vcan10 with 29-bit ids.
# Rates differ from the other generator's on purpose (0x1DB at 80 Hz, 0x284 at 40 Hz on both buses).
def leaf_streams(full_rate: bool = True) -> list[Stream]:
    """The message set; ``full_rate=False`` logs every message once a second (a 1 Hz logger)."""
    ev = [(0x1DB, 80, 8), (0x1DC, 80, 8), (0x1DA, 80, 8), (0x1D4, 40, 8), (0x11A, 80, 6), (0x55B, 10, 8),
          (0x54C, 10, 8), (0x54F, 10, 8), (0x5BC, 2, 8), (0x50C, 10, 6), (0x59E, 5, 4), (0x176, 40, 7),
          (0x180, 50, 5), (0x1F2, 40, 8), (0x390, 10, 8), (0x393, 10, 2), (0x5C0, 1, 8), (0x5A9, 1, 3),
          (0x55A, 10, 8), (0x00A, 20, 0), (0x7BB, 0.5, 1)]  # fmt: skip
    car = [(0x284, 40, 8), (0x5C5, 10, 8), (0x292, 25, 8), (0x280, 25, 8), (0x2DE, 25, 8),
           (0x358, 10, 4), (0x35D, 10, 8), (0x60D, 10, 8), (0x625, 10, 6), (0x6F6, 2, 1),
           (0x2A0, 20, 2), (0x215, 50, 3)]  # fmt: skip
    diag = [(0x18DAF1DB, 5, 8), (0x18DB33F1, 2, 8), (0x0CF00400, 10, 8), (0x1CFFAAB0, 1, 5)]
    out = [Stream("can1", i, r, d) for i, r, d in ev]
    out += [Stream("can0", i, r, d) for i, r, d in car]
    out += [Stream("can1", 0x284, 40, 8)]  # the speed is on both buses, as on a real Leaf
    out += [Stream("vcan10", i, r, d, True) for i, r, d in diag]
    if not full_rate:
        out = [Stream(s.iface, s.can_id, 1, s.dlc, s.extended) for s in out]
    return out


@dataclass
class Truth:
    """Per decoded frame (in file order): time (µs) and value, for the signals a test checks."""

    ts_us: dict[str, list[np.ndarray]] = field(default_factory=dict)
    value: dict[str, list[np.ndarray]] = field(default_factory=dict)
    fd_lines: list[int] = field(default_factory=list)  # 1-based line numbers of the FD-length lines
    frames: int = 0
    lines: int = 0

    def add(self, name: str, ts: np.ndarray, v: np.ndarray) -> None:
        """Append frames' values of one signal."""
        self.ts_us.setdefault(name, []).append(ts)
        self.value.setdefault(name, []).append(v)

    def signal(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(µs, value) of every frame carrying ``name``."""
        return np.concatenate(self.ts_us[name]), np.concatenate(self.value[name])


def _profile(t: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """Smooth physical signals at times ``t`` (s): a drive with accelerations and regen."""
    ph = seed * 0.37
    speed = np.clip(55 + 45 * np.sin(t / 97 + ph) + 12 * np.sin(t / 13.1), 0, 140)
    current = 25 + 90 * np.sin(t / 23.0 + ph) + 0.6 * speed  # + = discharge, negative in regen
    current = np.clip(current, -200, 380)
    voltage = 385 - 0.04 * current - 6 * np.sin(t / 3000)
    soc = 70 + 15 * np.sin(t / 5000 + ph)
    return {"speed": speed, "current": current, "voltage": voltage, "soc": soc}


def _encode(can_id: np.ndarray, ts_s: np.ndarray, truth: Truth) -> np.ndarray:
    """(n, 8) payloads: random for foreign ids, the Leaf signals (with CRC and counter) for the DBC's."""
    n = len(can_id)
    # Like a real bus: each message has its own mostly constant bytes, a 4-bit counter in byte 0 and
    # one slowly varying byte; the Leaf signals below overwrite their bits (unused bits stay 0).
    data = np.zeros((n, 8), np.uint8)
    for fid in np.unique(can_id).tolist():
        m = can_id == fid
        base = np.random.default_rng(fid).integers(0, 256, 8, dtype=np.uint8)
        data[m] = base
        data[m, 0] = (base[0] & 0xF0) | (np.arange(m.sum()) & 0xF)
        data[m, 3] = (base[3] + 20 * np.sin(ts_s[m] / 40 + fid)).astype(np.int64) & 0xFF
    data[np.isin(can_id, list(DBC_IDS))] = 0
    sig = _profile(ts_s, 0)
    us = np.round(ts_s * 1e6).astype(np.int64)
    m = can_id == 0x1DB
    if m.any():
        cur_raw = np.round(-sig["current"][m] * 2).astype(np.int64) & 0x7FF  # raw + = into the pack
        volt_raw = np.round(sig["voltage"][m] * 2).astype(np.int64)
        data[m, 0] = cur_raw >> 3
        data[m, 1] = (cur_raw & 7) << 5
        data[m, 2] = volt_raw >> 2
        data[m, 3] = (volt_raw & 3) << 6
        data[m, 6] = np.arange(m.sum()) % 4
        signed = np.where(cur_raw >= 1024, cur_raw - 2048, cur_raw)
        truth.add("current", us[m], -signed * 0.5)
        truth.add("voltage", us[m], volt_raw * 0.5)
    m = can_id == 0x1DC
    if m.any():
        dis = np.full(m.sum(), 400)  # 100 kW, charge 30 kW: never the 0x3FF sentinel
        chg = np.full(m.sum(), 120)
        data[m, 0] = dis >> 2
        data[m, 1] = ((dis & 3) << 6) | (chg >> 4)
        data[m, 2] = (chg & 0xF) << 4
    m = can_id == 0x55B
    if m.any():
        soc_raw = np.round(sig["soc"][m] * 10).astype(np.int64)
        data[m, 0] = soc_raw >> 2
        data[m, 1] = (soc_raw & 3) << 6
        truth.add("soc", us[m], soc_raw * 0.1)
    m = can_id == 0x5BC
    if m.any():
        data[m, 0] = 250 >> 2
        data[m, 1] = (250 & 3) << 6
        data[m, 4] = 95 << 1
    m = can_id == 0x54C
    if m.any():
        data[m, 6] = 2 * (15 + 40)  # 15 °C
    m = can_id == 0x284
    if m.any():
        sp = np.round(sig["speed"][m] * 100).astype(np.int64)
        data[m, 4] = sp >> 8
        data[m, 5] = sp & 0xFF
        truth.add("speed", us[m], sp * 0.01)
    crc = np.isin(can_id, [0x1DB, 0x1DC, 0x55B, 0x1DA, 0x1D4, 0x50C])
    data[crc, 7] = crc8_85(data[crc, :7])
    return data


def write_stamps(buf: np.ndarray, us: np.ndarray) -> None:
    """Columns 0-18 of each row of ``buf``: the candump -L stamp ``(SSSSSSSSSS.UUUUUU)`` of ``us``."""
    buf[:, 0] = ord("(")
    sec, frac = us // 1_000_000, us % 1_000_000
    for j in range(10):
        buf[:, 10 - j] = 48 + (sec // 10**j) % 10
    buf[:, 11] = ord(".")
    for j in range(6):
        buf[:, 17 - j] = 48 + (frac // 10**j) % 10
    buf[:, 18] = ord(")")


def _lines(us: np.ndarray, iface: list[bytes], iface_idx: np.ndarray, can_id: np.ndarray,
           ext: np.ndarray, dlc: np.ndarray, data: np.ndarray, fd: np.ndarray) -> bytes:  # fmt: skip
    """The candump -L text of frames (variable widths: interface, id width, payload length)."""
    n = len(us)
    ilen = np.array([len(s) for s in iface], np.int64)[iface_idx]
    idw = np.where(ext, 8, 3)
    nhex = 2 * dlc.astype(np.int64)
    fdmark = fd.astype(np.int64) * 2  # "##1" instead of "#": two more bytes
    width = 20 + ilen + 1 + idw + 1 + fdmark + nhex + 1  # "(s.u) " is 20 bytes
    w = int(width.max())
    buf = np.zeros((n, w), np.uint8)
    write_stamps(buf, us)
    buf[:, 19] = ord(" ")
    rows = np.arange(n)
    for k, name in enumerate(iface):
        sel = rows[iface_idx == k]
        for j, ch in enumerate(name):
            buf[sel, 20 + j] = ch
    col = 20 + ilen
    buf[rows, col] = ord(" ")
    col = col + 1
    for j in range(8):
        sel = j < idw
        digit = (can_id >> (4 * (idw - 1 - j)).clip(0)) & 0xF
        buf[rows[sel], (col + j)[sel]] = _HEX[digit[sel]]
    col = col + idw
    buf[rows, col] = ord("#")
    fsel = rows[fd]
    buf[fsel, col[fd] + 1] = ord("#")
    buf[fsel, col[fd] + 2] = ord("1")
    col = col + 1 + fdmark
    maxb = int(dlc.max()) if n else 0
    for j in range(maxb):
        sel = j < dlc
        b = data[sel, j]
        buf[rows[sel], (col + 2 * j)[sel]] = _HEX[b >> 4]
        buf[rows[sel], (col + 2 * j + 1)[sel]] = _HEX[b & 0xF]
    buf[rows, width - 1] = 10
    keep = np.arange(w)[None, :] < width[:, None]
    return buf[keep].tobytes()


def write_log(
    path: Path,
    hours: float,
    t0: float,
    *,
    full_rate: bool = True,
    jitter_us: float = 150.0,
    fd_every: int = 0,
    seed: int = 1,
    block_s: int = 300,
) -> Truth:
    """Write a gzip (``.gz``) or plain candump -L log of ``hours`` from epoch ``t0``; return its truth.

    ``fd_every`` > 0 inserts, every that many frames, a line a classic CAN decoder must refuse:
    alternately a CAN FD frame (``##``, 12 to 64 data bytes) and a classic line with an FD-length
    payload (more than 8 bytes).
    """
    rng = np.random.default_rng(seed)
    streams = leaf_streams(full_rate)
    ifaces = sorted({s.iface for s in streams})
    truth = Truth()
    seconds = int(round(hours * 3600))
    opener = igzip.open(path, "wb", compresslevel=2) if path.suffix == ".gz" else open(path, "wb")  # noqa: SIM115
    with opener as out:
        for b0 in range(0, seconds, block_s):
            n_s = min(block_s, seconds - b0)
            ts, ids, ext, dlc, idx = [], [], [], [], []
            for s in streams:
                k = int(round(n_s * s.rate))
                # each stream's own offset in the period (the speed on two buses arrives at other times)
                phase = ((s.can_id + 7 * ifaces.index(s.iface)) % 89) / 89 / s.rate
                t = t0 + b0 + (np.arange(k) / s.rate) + phase
                t = t + rng.normal(0, jitter_us * 1e-6, k) if jitter_us else t
                ts.append(t)
                ids.append(np.full(k, s.can_id, np.int64))
                ext.append(np.full(k, s.extended))
                dlc.append(np.full(k, s.dlc, np.int64))
                idx.append(np.full(k, ifaces.index(s.iface)))
            t = np.concatenate(ts)
            order = np.argsort(t, kind="stable")
            t = t[order]
            can_id, is_ext, dl, ii = (np.concatenate(a)[order] for a in (ids, ext, dlc, idx))
            # jitter may swap two frames by a few hundred µs: a logger writes them in arrival order
            us = np.round(t * 1e6).astype(np.int64)
            data = _encode(can_id, us / 1e6, truth)
            fd = np.zeros(len(us), bool)
            if fd_every:
                pos = np.arange(fd_every // 2, len(us), fd_every)
                extra_n = len(pos)
                ins_us = us[pos]
                ins_id = np.full(extra_n, 0x1DB, np.int64)
                ins_fd = np.arange(extra_n) % 2 == 0
                ins_dlc = rng.choice([12, 16, 20, 24, 32, 48, 64], extra_n)
                # positions of the inserted lines in the merged order
                us = np.insert(us, pos, ins_us)
                can_id = np.insert(can_id, pos, ins_id)
                is_ext = np.insert(is_ext, pos, False)
                ii = np.insert(ii, pos, ifaces.index("can1"))
                fd = np.insert(fd, pos, ins_fd)
                big = rng.integers(0, 256, size=(extra_n, 64), dtype=np.uint8)
                data = np.insert(np.pad(data, ((0, 0), (0, 56))), pos, big, axis=0)
                dl = np.insert(dl, pos, ins_dlc)
                at = pos + np.arange(extra_n)  # index of each inserted line after insertion
                truth.fd_lines.extend((truth.lines + at + 1).tolist())
            ifn = [s.encode() for s in ifaces]
            out.write(_lines(us, ifn, ii, can_id, is_ext, dl, data, fd))
            truth.lines += len(us)
    truth.frames = truth.lines - len(truth.fd_lines)
    return truth


def main() -> None:
    """Write a log from the command line."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", type=Path)
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--one-hz", action="store_true", help="log every message once a second")
    ap.add_argument(
        "--t0",
        type=float,
        default=1370296800.0,
        help="epoch of the first frame (default 2013-06-03 22:00 UTC)",
    )
    ap.add_argument("--fd-every", type=int, default=0)
    args = ap.parse_args()
    tr = write_log(args.path, args.hours, args.t0, full_rate=not args.one_hz, fd_every=args.fd_every)
    print(
        f"{args.path}: {tr.lines:,} lines, {tr.frames:,} frames, {args.path.stat().st_size / 2**20:.0f} MiB"
    )


if __name__ == "__main__":
    main()
