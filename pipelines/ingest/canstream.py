"""Bus-log frames to 1 Hz aggregates in bounded memory (the stream engine of ``build_can``).

A full-rate vehicle-day is ~65 M frames (~25 M of the DBC's messages): holding them all, as the
simple path does, costs gigabytes. Here frames flow through in blocks and only per-second partial
aggregates are kept (sums and counts for means, the last non-null value and its time for "last"
columns, frame counts), about a hundred bytes per message and second.

The rules are the simple path's (``build_can._read_frames`` + ``frames.sort_dedupe`` +
``decode.decode_message`` + ``resample.resample``), made incremental:
- clock jumps back: the running maximum of the file's clock is carried across blocks;
- overlap with earlier files: a frame inside an earlier file's span is dropped (that is what the
  whole-file rule amounts to, since every frame of a file lies inside the file's own span);
- sort and exact duplicates: no frame that survives the clock rule can lie more than the 1 s
  tolerance before the file's running maximum, so frames older than that are final and leave the
  buffer sorted; a later file starting before frames already released cannot be merged this way
  and raises :class:`NeedsWholeDay` (the caller then runs the simple path);
- stuck rolling counter: the previous frame's counter and time are carried per message; whether the
  rule applies at all depends on the median frame spacing of the whole day, which is decided
  exactly at the end from counts (spacings <= 50 ms, the largest of those, the smallest above), so
  the per-second partials of stuck frames are kept apart until then;
- partial seconds at block borders are merged at the end (sums add, the later "last" wins).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from pipelines.can.crc import crc8_rows
from pipelines.can.decode import FULL_RATE_MAX_DT_S, MessageSpec, decode_signals, extract_raw, payload_words
from pipelines.ingest.frames import Frames

US = 1_000_000
TOLERANCE_US = 1_000_000  # frames.clock_jumps_back's tolerance
BLOCK_FRAMES = 1 << 18  # frames gathered before a sort/decode step: amortises per-step overhead
_MEDIAN_LIMIT_US = FULL_RATE_MAX_DT_S * 1e6


class NeedsWholeDay(Exception):
    """The frames of two files interleave in time: only the whole-day sort gives the exact result."""


def _segments(sec: np.ndarray) -> np.ndarray:
    """Start index of each run of equal values in a sorted array."""
    if len(sec) == 0:
        return np.zeros(0, np.int64)
    return np.flatnonzero(np.r_[True, sec[1:] != sec[:-1]])


@dataclass
class _Partials:
    """Per-second partial aggregates of one message (lists of per-block arrays)."""

    secs: list[np.ndarray] = field(default_factory=list)  # second start (µs) of each count row
    counts: list[np.ndarray] = field(default_factory=list)  # frames in the second
    sums: dict[str, list[np.ndarray]] = field(default_factory=dict)  # mean columns: sum of non-null
    nonnull: dict[str, list[np.ndarray]] = field(default_factory=dict)  # mean columns: non-null count
    last_sec: dict[str, list[np.ndarray]] = field(default_factory=dict)  # last columns: second
    last_ts: dict[str, list[np.ndarray]] = field(default_factory=dict)  # ... time of the value
    last_val: dict[str, list[np.ndarray]] = field(default_factory=dict)  # ... the value
    sentinel: int = 0

    def add(self, ts: np.ndarray, cols: dict[str, np.ndarray], means: set[str], lasts: set[str]) -> None:
        """Aggregate frames (sorted by time) of one block per second."""
        if len(ts) == 0:
            return
        sec = (ts // US) * US
        st = _segments(sec)
        self.secs.append(sec[st])
        self.counts.append(np.diff(np.r_[st, len(ts)]))
        for c in means:
            v = cols[c]
            ok = ~np.isnan(v)
            self.sums.setdefault(c, []).append(np.add.reduceat(np.where(ok, v, 0.0), st))
            self.nonnull.setdefault(c, []).append(np.add.reduceat(ok.astype(np.int64), st))
        for c in lasts:
            v = cols[c]
            idx = np.where(np.isnan(v), -1, np.arange(len(v)))
            li = np.maximum.reduceat(idx, st)
            li = li[li >= 0]
            self.last_sec.setdefault(c, []).append(sec[li])
            self.last_ts.setdefault(c, []).append(ts[li])
            self.last_val.setdefault(c, []).append(v[li])


@dataclass
class _MessageState:
    """What one message id carries from block to block."""

    spec: MessageSpec
    seen: bool = False  # any frame of the id at all (before drops)
    dropped: Counter = field(default_factory=Counter)
    n_valid: int = 0  # frames that passed length and CRC (the counter rule needs > 2)
    last_ctr: int | None = None
    last_ts: int | None = None
    # exact "median spacing <= limit" from counts
    n_dt: int = 0
    n_dt_le: int = 0
    max_le: float = -np.inf
    min_gt: float = np.inf
    kept: _Partials = field(default_factory=_Partials)
    stuck: _Partials = field(default_factory=_Partials)  # frames the counter rule would drop

    def counter_rule_applies(self) -> bool:
        """``np.median(dt) <= limit`` over the whole day, from the carried counts."""
        if self.spec.counter is None or self.n_valid <= 2 or self.n_dt == 0:
            return False
        n, c = self.n_dt, self.n_dt_le
        if n % 2:
            return c >= (n + 1) // 2
        if c >= n // 2 + 1:
            return True
        if c <= n // 2 - 1:
            return False
        return (self.max_le + self.min_gt) / 2 <= _MEDIAN_LIMIT_US


class CanDayStream:
    """Feeds frames file by file; ``finish`` returns the 1 Hz frame of every column asked for.

    ``columns`` maps a DBC signal name to (telemetry column, "mean" or "last"). Battery columns are
    handled by the caller from the 0x1DB means (power needs per-frame V·I, passed as a derived
    signal ``_power``).
    """

    def __init__(self, table: dict[int, MessageSpec], columns: dict[str, tuple[str, str]]) -> None:
        self.table = table
        self.columns = columns
        self.msgs = {fid: _MessageState(spec) for fid, spec in table.items()}
        # signal name -> message id, the last message defining it wins (as in the simple path)
        self.sig_msg: dict[str, int] = {}
        for fid, spec in table.items():
            for s in spec.signals:
                if s.name not in ("CRC", spec.counter):
                    self.sig_msg[s.name] = fid
        if "_power" in columns and "BatteryCurrent" in self.sig_msg:
            self.sig_msg["_power"] = self.sig_msg["BatteryCurrent"]  # per-frame V·I, derived
        self.duplicates = 0
        # each message's slot (1..n; 0: none) by 11-bit id, to split a block by id in one stable sort
        # instead of one pass over the block per message
        self._slot: np.ndarray | None = None
        if all(fid < 4096 for fid in table) and len(table) < 255:
            self._slot = np.zeros(4096, np.uint8)
            for k, fid in enumerate(self.msgs):
                self._slot[fid] = k + 1
        self._buf: list[Frames] = []
        self._buf_n = 0
        self._released_max: int | None = None  # latest time already decoded
        self._file_max: int | None = None  # running clock maximum of the current file

    # ------------------------------------------------------------------------------ feeding
    def start_file(self) -> None:
        """A new file begins: its clock maximum starts afresh (the clock rule is per file)."""
        self._file_max = None

    def push(self, fr: Frames, file_max: int) -> None:
        """Frames of the current file that passed the clock and overlap rules; ``file_max`` is the
        file's running clock maximum so far."""
        if len(fr) == 0:
            return
        if self._released_max is not None and int(fr.ts_us.min()) <= self._released_max:
            raise NeedsWholeDay
        self._file_max = file_max
        self._buf.append(fr)
        self._buf_n += len(fr)
        if self._buf_n >= BLOCK_FRAMES:
            self._release(file_max - TOLERANCE_US)

    def end_file(self) -> None:
        """Everything of the file is final once it ends."""
        self._release(None)

    def _release(self, before_us: int | None) -> None:
        if not self._buf:
            return
        fr = self._buf[0] if len(self._buf) == 1 else Frames.concat(self._buf)
        if before_us is None:
            out, keep = fr, None
        elif bool(np.all(fr.ts_us[1:] >= fr.ts_us[:-1])):  # in time order: cut, no copies
            cut = int(np.searchsorted(fr.ts_us, before_us, side="left"))
            out, keep = fr.take(slice(0, cut)), fr.take(slice(cut, None))
        else:
            final = fr.ts_us < before_us
            out = fr.take(final)
            keep = fr.take(~final)
        self._buf = [keep] if keep is not None and len(keep) else []
        self._buf_n = len(keep) if keep is not None else 0
        if len(out):
            self._decode_block(out)

    def _decode_block(self, fr: Frames) -> None:
        """Sort, drop exact duplicates and decode one block of final frames.

        The simple path sorts by (time, id, payload); restricted to one id that is (time, payload),
        so a block already in time order is only re-sorted inside each id where two frames share a
        timestamp (the duplicates are among those).
        """
        ts, can_id, data, dlc = fr.ts_us, fr.can_id, fr.data, fr.dlc
        if len(ts) > 1 and not bool(np.all(ts[1:] >= ts[:-1])):  # jitter within the tolerance
            order = np.argsort(ts, kind="stable")
            ts, can_id, data, dlc = ts[order], can_id[order], data[order], dlc[order]
        self._released_max = int(ts[-1])
        for st, sel in zip(self.msgs.values(), self._by_message(can_id), strict=True):
            if len(sel) == 0:
                continue
            m_ts, m_data, m_dlc = ts[sel], data[sel], dlc[sel]
            if len(m_ts) > 1 and bool(np.any(m_ts[1:] == m_ts[:-1])):
                word = np.ascontiguousarray(m_data).view(">u8").ravel()
                order = np.lexsort((word, m_ts))
                m_ts, m_data, m_dlc, word = m_ts[order], m_data[order], m_dlc[order], word[order]
                dup = np.r_[False, (m_ts[1:] == m_ts[:-1]) & (word[1:] == word[:-1])]
                if dup.any():
                    self.duplicates += int(dup.sum())
                    m_ts, m_data, m_dlc = m_ts[~dup], m_data[~dup], m_dlc[~dup]
            self._decode_message(st, m_ts, m_data, m_dlc)

    def _by_message(self, can_id: np.ndarray) -> list[np.ndarray]:
        """Indices of each message's frames in the block (in ``self.msgs`` order, ascending)."""
        if self._slot is None:
            return [np.flatnonzero(can_id == fid) for fid in self.msgs]
        slot = np.where(can_id < 4096, self._slot[can_id & 4095], 0).astype(np.uint8)
        order = np.argsort(slot, kind="stable")  # a radix sort for 8-bit keys: one pass, positions kept
        ends = np.cumsum(np.bincount(slot, minlength=len(self.msgs) + 1))
        return [order[ends[k] : ends[k + 1]] for k in range(len(self.msgs))]

    def _decode_message(
        self, st: _MessageState, ts: np.ndarray, payload: np.ndarray, dlc: np.ndarray
    ) -> None:
        spec = st.spec
        st.seen = True
        keep = dlc >= spec.length
        st.dropped["bad_dlc"] += int(len(keep) - keep.sum())
        if spec.has_crc:
            bad = (crc8_rows(payload, 7) != payload[:, 7]) & keep
            st.dropped["bad_crc"] += int(bad.sum())
            keep &= ~bad
        if not keep.all():
            ts, payload = ts[keep], payload[keep]
        if len(ts) == 0:
            return
        st.n_valid += len(ts)
        be, le = payload_words(payload)
        stuck = None
        if spec.counter is not None:
            cspec = next(s for s in spec.signals if s.name == spec.counter)
            ctr = extract_raw(be, le, cspec)
            prev_ctr = np.r_[ctr[:1] if st.last_ctr is None else [st.last_ctr], ctr[:-1]]
            prev_ts = np.r_[ts[:1] if st.last_ts is None else [st.last_ts], ts[:-1]]
            dt = ts - prev_ts
            stuck = (ctr == prev_ctr) & (dt < 0.5e6)
            if st.last_ts is None:  # the day's first frame has no predecessor
                stuck[0] = False
                dt = dt[1:]
            st.n_dt += len(dt)
            le_mask = dt <= _MEDIAN_LIMIT_US
            n_le = int(le_mask.sum())
            st.n_dt_le += n_le
            if n_le:
                st.max_le = max(st.max_le, float(dt[le_mask].max()))
            if n_le < len(dt):
                st.min_gt = min(st.min_gt, float(dt[~le_mask].min()))
            st.last_ctr, st.last_ts = int(ctr[-1]), int(ts[-1])
        cols, sentinel = decode_signals(spec, be, le)
        means = {
            n
            for n, (_, how) in self.columns.items()
            if how == "mean" and self.sig_msg.get(n) == spec.frame_id
        }
        lasts = {
            n
            for n, (_, how) in self.columns.items()
            if how == "last" and self.sig_msg.get(n) == spec.frame_id
        }
        if "_power" in means and "BatteryVoltage" in cols:
            # raw current is + = into the pack; power is stored + = discharge
            cols["_power"] = cols["BatteryVoltage"] * -cols["BatteryCurrent"] / 1000
        if stuck is None or not stuck.any():
            st.kept.sentinel += int(sentinel.sum())
            st.kept.add(ts, cols, means, lasts)
            return
        ok = ~stuck
        st.kept.sentinel += int(sentinel[ok].sum())
        st.stuck.sentinel += int(sentinel[stuck].sum())
        st.kept.add(ts[ok], {c: v[ok] for c, v in cols.items()}, means, lasts)
        st.stuck.add(ts[stuck], {c: v[stuck] for c, v in cols.items()}, means, lasts)

    # ------------------------------------------------------------------------------ result
    def dropped(self) -> Counter:
        """Frames dropped by reason (and nulled sentinel values), as the simple path counts them."""
        out: Counter = Counter()
        out["duplicate"] += self.duplicates
        for st in self.msgs.values():
            out.update(st.dropped)
            out["sentinel"] += st.kept.sentinel
            if st.counter_rule_applies():
                out["stuck_counter"] += sum(int(c.sum()) for c in st.stuck.counts)
            else:
                out["sentinel"] += st.stuck.sentinel
        return out

    def seen(self, fid: int) -> bool:
        """Whether any frame of message ``fid`` was read (before drops)."""
        return fid in self.msgs and self.msgs[fid].seen

    def seen_any(self) -> bool:
        """Whether any frame of a known message reached the decoder."""
        return any(st.seen for st in self.msgs.values())

    def kept_frames(self, fid: int) -> int:
        """Frames of ``fid`` that survived every rule."""
        st = self.msgs[fid]
        parts = [st.kept] + ([] if st.counter_rule_applies() else [st.stuck])
        return int(sum(int(c.sum()) for p in parts for c in p.counts))

    def _parts(self, st: _MessageState) -> list[_Partials]:
        return [st.kept] if st.counter_rule_applies() else [st.kept, st.stuck]

    def counts_per_second(self, fid: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`counts` in numpy: (seconds ascending, frames in each); integer sums, so exact."""
        secs, cnts = [], []
        for f, st in self.msgs.items():
            if fid is None or f == fid:
                for p in self._parts(st):
                    secs.extend(p.secs)
                    cnts.extend(p.counts)
        if not secs:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        sec, cnt = np.concatenate(secs), np.concatenate(cnts).astype(np.int64)
        order = np.argsort(sec, kind="stable")
        sec, cnt = sec[order], cnt[order]
        first = _segments(sec)
        return sec[first], np.add.reduceat(cnt, first)

    def per_second(self, signal: str, how: str) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`means` (``how="mean"``) or :meth:`lasts` in numpy: (seconds ascending, values; NaN
        where null), or None when a second has partials of more than one block, whose merge (a float
        sum, the last of several) is left to the polars frames. Each second in one block is what a
        1 Hz day is, and there the value is the block's own: the same as polars' of one row."""
        st = self.msgs[self.sig_msg[signal]]
        parts = self._parts(st)
        if how == "mean":
            secs = [a for p in parts for a in p.secs]
            sums = [a for p in parts for a in p.sums.get(signal, [])]
            nn = [a for p in parts for a in p.nonnull.get(signal, [])]
        else:
            secs = [a for p in parts for a in p.last_sec.get(signal, [])]
            sums = [a for p in parts for a in p.last_val.get(signal, [])]
        if not secs:
            return np.zeros(0, np.int64), np.zeros(0)
        sec = np.concatenate(secs)
        order = np.argsort(sec, kind="stable")
        sec = sec[order]
        if len(sec) > 1 and bool(np.any(sec[1:] == sec[:-1])):
            return None
        val = np.concatenate(sums)[order]
        if how == "mean":
            k = np.concatenate(nn)[order]
            with np.errstate(invalid="ignore", divide="ignore"):
                val = np.where(k > 0, val / k, np.nan)
        return sec, val

    def counts(self, fid: int | None = None) -> pl.LazyFrame:
        """Frames per second (``ts_us``, ``n``): of one message, or of every message when None.

        The per-second frames are lazy, for a caller to fold into its own query; the full-rate day's
        build collects each one before the next (``build_can._can_seconds_stream``): held together
        in one plan, every signal's inputs stayed in memory until the end."""
        secs, cnts = [], []
        for f, st in self.msgs.items():
            if fid is not None and f != fid:
                continue
            for p in self._parts(st):
                secs.extend(p.secs)
                cnts.extend(p.counts)
        if not secs:
            return pl.LazyFrame(schema={"ts_us": pl.Int64, "n": pl.Int64})
        df = pl.DataFrame({"ts_us": np.concatenate(secs), "n": np.concatenate(cnts).astype(np.int64)})
        return df.lazy().group_by("ts_us").agg(pl.col("n").sum()).sort("ts_us")

    def means(self, signal: str) -> pl.LazyFrame:
        """Per-second mean (``ts_us``, ``signal``; null where every value was null)."""
        st = self.msgs[self.sig_msg[signal]]
        secs, sums, nn = [], [], []
        for p in self._parts(st):
            secs.extend(p.secs)
            sums.extend(p.sums.get(signal, []))
            nn.extend(p.nonnull.get(signal, []))
        if not secs:
            return pl.LazyFrame(schema={"ts_us": pl.Int64, signal: pl.Float64})
        df = pl.DataFrame({"ts_us": np.concatenate(secs), "s": np.concatenate(sums), "k": np.concatenate(nn)})
        df = df.lazy().group_by("ts_us").agg(pl.col("s").sum(), pl.col("k").sum())
        return df.select(
            "ts_us", pl.when(pl.col("k") > 0).then(pl.col("s") / pl.col("k")).otherwise(None).alias(signal)
        ).sort("ts_us")

    def lasts(self, signal: str) -> pl.LazyFrame:
        """Per-second last non-null value (``ts_us`` = second start, ``signal``)."""
        st = self.msgs[self.sig_msg[signal]]
        secs, tss, vals = [], [], []
        for p in self._parts(st):
            secs.extend(p.last_sec.get(signal, []))
            tss.extend(p.last_ts.get(signal, []))
            vals.extend(p.last_val.get(signal, []))
        if not secs:
            return pl.LazyFrame(schema={"ts_us": pl.Int64, signal: pl.Float64})
        df = pl.DataFrame(
            {"ts_us": np.concatenate(secs), "t": np.concatenate(tss), signal: np.concatenate(vals)}
        )
        return (
            df.lazy()
            .sort("ts_us", "t", maintain_order=True)
            .group_by("ts_us")
            .agg(pl.col(signal).last())
            .sort("ts_us")
        )
