"""Writes one vehicle's landing folder: a candump log and an NMEA file per local day.

File faults are injected here, on the day's frames and text, and recorded with the time they hit.
Output is byte-identical for a seed: every random draw comes from the vehicle's generators in a
fixed order, and gzip is written with mtime 0 and no file name.
"""

from __future__ import annotations

import gzip
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import numpy as np

from pipelines.simulate import frames as fr
from pipelines.simulate import nmea
from pipelines.simulate.faults import FaultConfig
from pipelines.simulate.samples import Samples, take

GZIP_LEVEL = 3  # the two-year default stays fast; candump text compresses about 5x at this level


@dataclass
class DayWriter:
    """Writes day files for one vehicle and records file faults."""

    folder: Path
    vehicle_id: str
    rate: str
    cfg: FaultConfig
    rng: np.random.Generator
    fault_rows: list[dict] = field(default_factory=list)
    frames_written: int = 0
    files_written: int = 0
    days_written: int = 0
    _counter: int = 0

    def log_name(self, d: date) -> str:
        return f"{self.vehicle_id}_{d.isoformat()}.log.gz"

    def nmea_name(self, d: date) -> str:
        return f"{self.vehicle_id}_{d.isoformat()}.nmea"

    def _fault(self, kind: str, t0_s: float, t1_s: float, file: str, detail: str) -> None:
        self.fault_rows.append(
            {
                "vehicle_id": self.vehicle_id,
                "start_s": float(t0_s),
                "end_s": float(t1_s),
                "kind": kind,
                "severity": 0.0,
                "trip_id": None,
                "detail": detail,
                "file": file,
            }
        )

    def write_empty(self, d: date) -> None:
        """A day the logger woke and wrote nothing: zero-byte files (fault ``empty_file``)."""
        for name in (self.log_name(d), self.nmea_name(d)):
            (self.folder / name).write_bytes(b"")
            self.files_written += 1
        self.days_written += 1
        self._fault("empty_file", 0.0, 0.0, self.log_name(d), "0-byte log and NMEA file")

    def maybe_empty(self, d: date) -> None:
        """On a day without driving, the rare empty-file fault."""
        if self.rng.random() < self.cfg.empty_file_prob:
            self.write_empty(d)

    def write_day(self, d: date, rows: Samples) -> None:
        """Both files of local day ``d`` from its logged seconds (lapsed seconds already excluded)."""
        rows = take(rows, ~rows["drop"])
        if rows["sec"].size == 0:
            return
        frames = fr.build_frames(rows, self.rate, self.rng, self._counter)
        self._counter += int(np.count_nonzero(frames.can_id == 0x1DB))
        frames = self._frame_faults(frames, self.log_name(d))
        text = fr.format_candump(frames)
        text = self._text_faults(text, frames, self.log_name(d))
        (self.folder / self.log_name(d)).write_bytes(gzip.compress(text, compresslevel=GZIP_LEVEL, mtime=0))
        self.frames_written += len(frames)
        nm = self._nmea_text(rows, self.nmea_name(d))
        (self.folder / self.nmea_name(d)).write_bytes(nm)
        self.files_written += 2
        self.days_written += 1

    # ----------------------------------------------------------------- frame faults
    def _frame_faults(self, f: fr.Frames, name: str) -> fr.Frames:
        rng, cfg, n = self.rng, self.cfg, len(f)
        t = f.ts_us / 1e6
        if n < 100:
            return f
        bad = np.zeros(0, dtype=np.int64)  # frames given a bad CRC: never duplicated, so counts stay exact
        if rng.random() < cfg.stuck_counter_file_prob:
            idx = np.flatnonzero(f.can_id == 0x1DB)
            k = int(rng.integers(2, 9))
            sec = f.ts_us[idx] // 1_000_000
            for _ in range(50):  # inside a stretch without a lapse, so it freezes k consecutive seconds
                a = int(rng.integers(0, max(idx.size - k, 1)))
                if a + k <= idx.size and sec[a + k - 1] - sec[a] == k - 1:
                    break
            f.data[idx[a + 1 : a + k]] = f.data[idx[a]]  # frozen payload: same values, same counter
            self._fault(
                "stuck_counter",
                t[idx[a]],
                t[idx[min(a + k - 1, idx.size - 1)]],
                name,
                f"{k} frames of 0x1DB frozen",
            )
        if rng.random() < cfg.bad_crc_file_prob:
            cand = np.flatnonzero(np.isin(f.can_id, fr.CRC_IDS))
            bad = np.sort(rng.choice(cand, int(rng.integers(1, 5)), replace=False))
            for i in bad:
                byte, bit = int(rng.integers(0, 8)), int(rng.integers(0, 8))
                f.data[i, byte] ^= np.uint8(1 << bit)  # one flipped bit anywhere: the CRC no longer holds
                self._fault("bad_crc", t[i], t[i], name, f"0x{int(f.can_id[i]):03X} byte {byte} bit {bit}")
        if rng.random() < cfg.duplicate_file_prob:
            dup = np.sort(
                rng.choice(np.setdiff1d(np.arange(n), bad), int(rng.integers(1, 11)), replace=False)
            )
            order = np.sort(np.concatenate([np.arange(n), dup]), kind="stable")
            for i in dup:
                self._fault("duplicate_frame", t[i], t[i], name, f"0x{int(f.can_id[i]):03X} repeated")
            f = f.take(order)
            n, t = len(f), f.ts_us / 1e6
        if rng.random() < cfg.out_of_order_file_prob:
            order = np.arange(n)
            for _ in range(int(rng.integers(1, 6))):
                i = int(rng.integers(0, n - 60))
                j = i + int(rng.integers(2, 50))
                order[i : j + 1] = np.roll(order[i : j + 1], -1)  # frame i is written after later ones
                self._fault(
                    "out_of_order", t[order[j]], t[order[j - 1]], name, f"frame moved {j - i} lines later"
                )
            f = f.take(order)
        return f

    def _text_faults(self, text: bytes, f: fr.Frames, name: str) -> bytes:
        rng, cfg = self.rng, self.cfg
        n = len(f)
        if n == 0:
            return text
        if rng.random() < cfg.corrupt_line_file_prob:
            buf = bytearray(text)
            for i in np.sort(rng.choice(n, int(rng.integers(1, 4)), replace=False)):
                a = int(i) * fr.LINE_BYTES
                style = int(rng.integers(0, 3))
                if style == 0:  # printable noise over part of the line, newline kept (the file stays ASCII)
                    buf[a + 5 : a + 40] = bytes(rng.integers(33, 127, 35, dtype=np.uint8).tolist())
                elif style == 1:  # the frame text cut in the middle, padded with blanks
                    cut = int(rng.integers(8, 40))
                    buf[a + cut : a + 45] = b" " * (45 - cut)
                else:  # a wrong character in the identifier/payload
                    buf[a + 26 : a + 29] = b"ZZ#"
                self._fault(
                    "corrupt_line",
                    f.ts_us[i] / 1e6,
                    f.ts_us[i] / 1e6,
                    name,
                    f"line {int(i) + 1}, style {style}",
                )
            text = bytes(buf)
        if rng.random() < cfg.truncated_last_line_prob:
            cut = int(rng.integers(5, fr.LINE_BYTES - 2))
            text = text[: len(text) - fr.LINE_BYTES + cut]
            self._fault(
                "truncated_last_line",
                f.ts_us[-1] / 1e6,
                f.ts_us[-1] / 1e6,
                name,
                f"{cut} of {fr.LINE_BYTES} bytes kept",
            )
        return text

    def _nmea_text(self, rows: Samples, name: str) -> bytes:
        groups = nmea.sentences(rows)
        out = nmea.lines(groups)
        rng, cfg = self.rng, self.cfg
        if out and rng.random() < cfg.nmea_bad_checksum_file_prob:
            secs = np.sort(np.concatenate([k for k, _ in groups])) // 2
            for i in np.sort(rng.choice(len(out), int(rng.integers(1, 4)), replace=False)):
                line = bytearray(out[i])
                j = line.index(b"*") - 3
                line[j] = ord("7") if line[j] != ord("7") else ord("3")  # a changed digit: checksum fails
                out[i] = bytes(line)
                self._fault("nmea_bad_checksum", secs[i], secs[i] + 1, name, f"sentence {int(i) + 1}")
        text = b"".join(out)
        if out and rng.random() < cfg.truncated_last_line_prob:
            cut = int(rng.integers(5, len(out[-1]) - 3))
            text = text[: len(text) - len(out[-1]) + cut]
            t_last = float(rows["sec"][-1])
            self._fault(
                "truncated_last_line", t_last, t_last + 1, name, f"{cut} of {len(out[-1])} bytes kept"
            )
        return text
