"""The CAN day: bus logs of one format (+ NMEA side files) to 1 Hz battery, slow-signal and GPS columns.

Two engines give the same table and report. ``stream`` (the default) parses fast, file by file and
chunk by chunk, and keeps only per-second partials (``canstream.py``); ``simple`` reads every file
whole with the per-line regex and holds the day's frames in memory: it is the reference the stream
is tested against, and the fallback when files interleave in time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from pipelines.can.decode import DecodedMessage, MessageSpec, decode_message, load_signal_table
from pipelines.ingest.canstream import TOLERANCE_US, CanDayStream, NeedsWholeDay
from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.derive import derive
from pipelines.ingest.discover import FileEntry
from pipelines.ingest.errors import DayLog, IngestIssue
from pipelines.ingest.formats import registry
from pipelines.ingest.frames import (
    BULK_GAP_US,
    FileTally,
    Frames,
    clock_jumps_back,
    id_counts,
    index_in,
    sort_dedupe,
)
from pipelines.ingest.quality import day_profile
from pipelines.ingest.resample import MEAN, Agg, last, resample

# A frame further than this outside its file's indexed span (the bulk of its timestamps) is a clock
# jump of days or years or a garbled timestamp: dropped and reported, never the start of a new clock
# run (the span is sampled at chunk ends, so the margin is the bulk rule's own day, not less).
SPAN_MARGIN_US = BULK_GAP_US

# Signal names (in the DBC) -> telemetry column, with their resampling rule (docs/contracts.md).
CAN_SLOW_SIGNALS: dict[str, tuple[str, Agg]] = {
    "SOC": ("soc_pct", last(10)),
    "GIDs": ("gids", last(10)),
    "AmbientTemp": ("ambient_c", last(60)),
    "ClimateOn": ("hvac_on", last(10)),
    "HeaterPowerEstimate": ("heater_power_w", last(10)),
    "ChargePowerLimit": ("charge_limit_kw", last(10)),
    "DischargePowerLimit": ("discharge_limit_kw", last(10)),
    "VehicleSpeed": ("speed_can_kmh", MEAN),
}


@dataclass(frozen=True)
class _BusLogs:
    """The day's bus logs of one format and what reading them needs."""

    vehicle_dir: Path
    files: list[FileEntry]
    fmt: registry.Format
    wanted: np.ndarray  # ids of the DBC's messages
    table: dict[int, MessageSpec]
    dbc_name: str

    def in_order(self) -> list[FileEntry]:
        """The files by start time (then name): the order both engines apply the per-file rules in."""
        return sorted(self.files, key=lambda e: (e.start_us or 0, e.name))


def build_can_day(
    vehicle_dir: Path,
    config: VehicleConfig,
    files: list[FileEntry],
    gps: list[FileEntry],
    log: DayLog,
    fmt: str,
    engine: str = "stream",
) -> pl.DataFrame | None:
    """Derived 1 Hz rows of the day's bus logs of format ``fmt`` joined with the GPS side files."""
    table = load_signal_table(config.dbc)
    logs = _BusLogs(
        vehicle_dir,
        files,
        registry.get(fmt),
        np.array(sorted(table), dtype=np.uint32),
        table,
        config.dbc.name,
    )
    out = None
    if engine == "stream":
        trial = DayLog()
        try:
            out = _can_seconds_stream(logs, trial)
        except NeedsWholeDay:  # files interleave in time: only the whole-day sort is exact
            engine = "simple"
        else:
            log.absorb(trial)
    if engine == "simple":
        out = _can_seconds_simple(logs, log)
    if out is None:
        return None
    seconds, has_can_speed = out
    seconds = seconds.lazy().with_columns(
        (pl.col("hvac_on") > 0.5).alias("hvac_on"), pl.lit(None, dtype=pl.Int32).alias("source_trip")
    )
    df = _join_gps(vehicle_dir, config, seconds, gps, log).collect()
    profile = day_profile(config, fmt, log.extra)
    return derive(df, cadence_s=1.0, has_can_speed=has_can_speed, profile=profile)


def _wrong_car(name: str, counts: dict[int, int], dbc_name: str) -> IngestIssue:
    n = sum(counts.values())
    top = ", ".join(f"0x{i:X}" for i, _ in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))[:6])
    return IngestIssue(
        name,
        None,
        "error",
        f"wrong car? {n} CAN frames but none of the messages of {dbc_name} "
        f"(most frequent ids: {top}); expected a Nissan Leaf EV-CAN log "
        "(0x1DB battery, 0x55B SOC, ...) or a vehicle.toml naming the right DBC",
    )


def _lines_warning(name: str, lines: list[int], what: str) -> IngestIssue:
    """A warning about some lines of a file: ``what`` says what, then the first five line numbers."""
    return IngestIssue(name, lines[0], "warning", what.format(shown=", ".join(str(x) for x in lines[:5])))


def _clock_warning(name: str, lines: list[int], n_behind: int) -> IngestIssue:
    return _lines_warning(
        name,
        lines,
        f"clock jumps back at line(s) {{shown}}: dropped {n_behind} frames until it "
        "caught up with the time already logged",
    )


def _outside_warning(name: str, lines: list[int], n: int) -> IngestIssue:
    return _lines_warning(
        name,
        lines,
        f"{n} frame(s) far outside the file's own time span (a clock jump or a garbled timestamp) were "
        "dropped, at line(s) {shown}",
    )


def _outside(e: FileEntry, ts_us: np.ndarray) -> np.ndarray:
    """Frames outside the file's indexed (bulk) span by more than ``SPAN_MARGIN_US``."""
    if e.start_us is None or e.end_us is None:
        return np.zeros(len(ts_us), bool)
    return (ts_us < e.start_us - SPAN_MARGIN_US) | (ts_us > e.end_us + SPAN_MARGIN_US)


def _overlap_warning(name: str, pname: str, o0: int, o1: int, n: int) -> IngestIssue:
    return IngestIssue(
        name,
        None,
        "warning",
        f"covers the same seconds as {pname} ({(o1 - o0) / 1e6:.0f} s overlap): kept {pname}'s "
        f"frames there and dropped {n} of this file",
    )


def _no_battery(log: DayLog) -> None:
    log.issues.append(
        IngestIssue(
            log.files[0] if log.files else "(vehicle folder)",
            None,
            "error",
            "no battery current/voltage frames (0x1DB) survived decoding; cannot compute energy",
        )
    )


# ------------------------------------------------------------------------------------ simple
def _read_frames(logs: _BusLogs, log: DayLog) -> Frames:
    """The simple path: every file read whole, the day's frames in memory."""
    parts: list[Frames] = []
    spans: list[tuple[int, int, str]] = []
    for e in logs.in_order():
        fr_all, counts, issues = logs.fmt.read(logs.vehicle_dir / e.name, e.name, None, fast=False)
        log.issues.extend(issues)
        log.frames_read += counts.get("frames_read", len(fr_all))
        log.dropped["corrupt_line"] += counts.get("corrupt_line", 0)
        known = np.isin(fr_all.can_id, logs.wanted)
        if len(fr_all) and not known.any():
            log.issues.append(_wrong_car(e.name, id_counts(fr_all.can_id), logs.dbc_name))
            continue
        fr = fr_all.take(known)
        fr.files = [e.name]
        log.files.append(e.name)
        far = _outside(e, fr.ts_us)
        if far.any():
            log.issues.append(_outside_warning(e.name, [int(x) for x in fr.line[far][:5]], int(far.sum())))
            log.dropped["outside_span"] += int(far.sum())
            fr = fr.take(~far)
        behind, jumps = clock_jumps_back(fr.ts_us)
        if len(jumps):
            log.issues.append(_clock_warning(e.name, [int(fr.line[j]) for j in jumps[:5]], int(behind.sum())))
            log.dropped["out_of_order"] += int(behind.sum())
            fr = fr.take(~behind)
        if len(fr) == 0:
            continue
        s0, s1 = int(fr.ts_us.min()), int(fr.ts_us.max())
        for p0, p1, pname in spans:
            if s0 <= p1 and p0 <= s1:
                o0, o1 = max(s0, p0), min(s1, p1)
                inside = (fr.ts_us >= o0) & (fr.ts_us <= o1)
                log.issues.append(_overlap_warning(e.name, pname, o0, o1, int(inside.sum())))
                log.dropped["overlap"] += int(inside.sum())
                fr = fr.take(~inside)
        spans.append((s0, s1, e.name))
        parts.append(fr)
    return Frames.concat(parts)


def _decoded_frame(msg: DecodedMessage, cols: dict[str, str]) -> pl.DataFrame:
    data = {"ts_us": msg.ts_us}
    for sig, col in cols.items():
        data[col] = msg.signals[sig]
    return pl.DataFrame(data).with_columns(pl.col(c).fill_nan(None) for c in cols.values())


def _can_seconds_simple(logs: _BusLogs, log: DayLog) -> tuple[pl.DataFrame, bool] | None:
    """1 Hz battery and slow-signal columns with the whole day's frames in memory (the reference)."""
    frames = _read_frames(logs, log)
    if len(frames) == 0:
        return None
    frames, ndup = sort_dedupe(frames)
    log.dropped["duplicate"] += ndup
    by_signal: dict[str, DecodedMessage] = {}
    kept_ts = []
    for fid, spec in logs.table.items():
        sel = frames.can_id == fid
        if not sel.any():
            continue
        msg = decode_message(spec, frames.ts_us[sel], frames.data[sel], frames.dlc[sel])
        for reason, n in msg.dropped.items():
            log.dropped[reason] += n
        kept_ts.append(msg.ts_us)
        for sig in msg.signals:
            by_signal[sig] = msg
    battery = by_signal.get("BatteryCurrent")
    if battery is None or "BatteryVoltage" not in battery.signals:
        _no_battery(log)
        return None
    # Raw 0x1DB current is + = into the pack; the telemetry stores + = discharge.
    i_dis = -battery.signals["BatteryCurrent"]
    v = battery.signals["BatteryVoltage"]
    prim = pl.DataFrame(
        {
            "ts_us": battery.ts_us,
            "battery_voltage_v": v,
            "battery_current_a": i_dis,
            "battery_power_kw": v * i_dis / 1000,
        }
    ).with_columns(
        pl.col(c).fill_nan(None) for c in ("battery_voltage_v", "battery_current_a", "battery_power_kw")
    )
    others = []
    has_can_speed = False
    for sig, (col, agg) in CAN_SLOW_SIGNALS.items():
        msg = by_signal.get(sig)
        if msg is None:
            others.append((pl.DataFrame(schema={"ts_us": pl.Int64, col: pl.Float64}), {col: agg}))
            continue
        has_can_speed |= sig == "VehicleSpeed" and len(msg.ts_us) > 0
        others.append((_decoded_frame(msg, {sig: col}), {col: agg}))
    df = resample(
        prim, {"battery_voltage_v": MEAN, "battery_current_a": MEAN, "battery_power_kw": MEAN}, others
    )
    # n_frames: every kept frame of a known message in the second, not only battery frames
    all_ts = np.concatenate(kept_ts)
    counts = pl.DataFrame({"ts_us": (all_ts // 1_000_000) * 1_000_000}).group_by("ts_us").len("n_frames")
    df = df.drop("n_frames").join(counts, on="ts_us", how="left")
    return df, has_can_speed


# ------------------------------------------------------------------------------------ stream
def _can_seconds_stream(logs: _BusLogs, log: DayLog) -> tuple[pl.LazyFrame, bool] | None:
    """The same columns as :func:`_can_seconds_simple`, streamed file by file, block by block."""
    columns = {
        "BatteryVoltage": ("battery_voltage_v", "mean"),
        "BatteryCurrent": ("battery_current_a", "mean"),
        "_power": ("battery_power_kw", "mean"),
        **{sig: (col, agg.how) for sig, (col, agg) in CAN_SLOW_SIGNALS.items()},
    }
    stream = CanDayStream(logs.table, columns)
    _stream_files(logs, log, stream)
    log.dropped.update(stream.dropped())
    bat = stream.sig_msg.get("BatteryCurrent")
    if bat is None or stream.sig_msg.get("BatteryVoltage") != bat or not stream.seen(bat):
        if stream.seen_any():
            _no_battery(log)
        return None
    fast = _seconds_numpy(stream, bat)
    if fast is not None:
        return fast
    # Eager, one signal at a time: each per-second frame is built, joined and its inputs freed before
    # the next. As one lazy query every signal's inputs were held until the collect: a 24-hour
    # full-rate day peaked at 552 MiB against 456 (bench/bench_ingest.py --hours 24).
    df = (
        stream.counts(bat)
        .collect()
        .select("ts_us")
        .join(
            stream.means("BatteryVoltage").collect().rename({"BatteryVoltage": "battery_voltage_v"}),
            on="ts_us",
            how="left",
        )
        .join(
            stream.means("BatteryCurrent")
            .collect()
            .select("ts_us", (-pl.col("BatteryCurrent")).alias("battery_current_a")),
            on="ts_us",
            how="left",
        )
        .join(stream.means("_power").collect().rename({"_power": "battery_power_kw"}), on="ts_us", how="left")
    )
    has_can_speed = False
    for sig, (col, agg) in CAN_SLOW_SIGNALS.items():
        fid = stream.sig_msg.get(sig)
        if fid is None or not stream.seen(fid):
            df = df.with_columns(pl.lit(None, dtype=pl.Float64).alias(col))
            continue
        has_can_speed |= sig == "VehicleSpeed" and stream.kept_frames(fid) > 0
        if agg.how == "last":
            per_sec = stream.lasts(sig).collect().rename({sig: col})
            df = df.join_asof(
                per_sec, on="ts_us", strategy="backward", tolerance=int(agg.max_age_s * 1_000_000)
            )
        else:
            df = df.join(stream.means(sig).collect().rename({sig: col}), on="ts_us", how="left")
    counts = stream.counts().collect().rename({"n": "n_frames"})
    return df.join(counts, on="ts_us", how="left").sort("ts_us").lazy(), has_can_speed


def _seconds_numpy(stream: CanDayStream, bat: int) -> tuple[pl.LazyFrame, bool] | None:
    """:func:`_can_seconds_stream`'s columns in numpy, when every second of every column lies in one
    block (a 1 Hz day), else None: its polars query, about twenty steps at a fixed 0.3-1 ms each, was
    a third of a 1 Hz day's build. Joins by second are lookups in sorted unique seconds; the "last"
    columns take the latest second at most their age before (polars' backward asof, tolerance
    inclusive)."""
    ts, _ = stream.counts_per_second(bat)
    cols: dict[str, np.ndarray] = {"ts_us": ts}
    wanted = [("BatteryVoltage", "battery_voltage_v"), ("BatteryCurrent", "battery_current_a")]
    for sig, col in [*wanted, ("_power", "battery_power_kw")]:
        got = stream.per_second(sig, "mean")
        if got is None:
            return None
        cols[col] = _at_seconds(ts, *got, None)
    cols["battery_current_a"] = -cols["battery_current_a"]  # raw current is + = into the pack
    has_can_speed = False
    for sig, (col, agg) in CAN_SLOW_SIGNALS.items():
        fid = stream.sig_msg.get(sig)
        if fid is None or not stream.seen(fid):
            cols[col] = np.full(len(ts), np.nan)
            continue
        has_can_speed |= sig == "VehicleSpeed" and stream.kept_frames(fid) > 0
        got = stream.per_second(sig, agg.how)
        if got is None:
            return None
        cols[col] = _at_seconds(ts, *got, int(agg.max_age_s * 1_000_000) if agg.how == "last" else None)
    n_sec, n = stream.counts_per_second()
    frames = np.zeros(len(ts), np.int64)
    found = index_in(ts, n_sec)
    frames[found >= 0] = n[found[found >= 0]]
    df = pl.DataFrame(
        {c: v if c == "ts_us" else pl.Series(c, v, nan_to_null=True) for c, v in cols.items()}
        | {"n_frames": pl.Series(frames).scatter(np.flatnonzero(found < 0), None)},
    )
    return df.lazy(), has_can_speed


def _at_seconds(ts: np.ndarray, secs: np.ndarray, values: np.ndarray, max_age_us: int | None) -> np.ndarray:
    """``values`` (one per second of ``secs``, sorted) at the seconds ``ts``, NaN where none: the same
    second, or (``max_age_us``) the latest second at most that much before."""
    out = np.full(len(ts), np.nan)
    if not len(secs):
        return out
    if max_age_us is None:
        at = index_in(ts, secs)
        ok = at >= 0
    else:
        at = np.searchsorted(secs, ts, side="right") - 1
        ok = at >= 0
        ok[ok] = ts[ok] - secs[at[ok]] <= max_age_us
    out[ok] = values[at[ok]]
    return out


def _stream_files(logs: _BusLogs, log: DayLog, stream: CanDayStream) -> None:
    """Every file's frames into ``stream`` with the simple path's per-file rules, chunk by chunk."""
    assert logs.fmt.chunks is not None  # every bus-log format can be streamed
    spans: list[tuple[int, int, str]] = []
    for e in logs.in_order():
        stream.start_file()
        st = _FileState(len(spans), e)
        tally = FileTally()
        for fr in logs.fmt.chunks(logs.vehicle_dir / e.name, e.name, logs.wanted, tally):
            _stream_chunk(fr, st, spans, stream)
        stream.end_file()
        log.issues.extend(tally.issues)
        log.frames_read += tally.frames_read
        log.dropped["corrupt_line"] += tally.corrupt_line
        if not st.any_known:
            if tally.id_counts:
                log.issues.append(_wrong_car(e.name, tally.id_counts, logs.dbc_name))
            continue
        log.files.append(e.name)
        if st.n_outside:
            log.issues.append(_outside_warning(e.name, st.outside_lines, st.n_outside))
            log.dropped["outside_span"] += st.n_outside
        if st.n_behind:
            log.issues.append(_clock_warning(e.name, st.jump_lines, st.n_behind))
            log.dropped["out_of_order"] += st.n_behind
        if st.s0 is None or st.s1 is None:
            continue
        for (p0, p1, pname), n in zip(spans, st.inside, strict=True):
            if st.s0 <= p1 and p0 <= st.s1:
                log.issues.append(_overlap_warning(e.name, pname, max(st.s0, p0), min(st.s1, p1), n))
                log.dropped["overlap"] += n
        spans.append((st.s0, st.s1, e.name))


@dataclass
class _FileState:
    """What the per-file rules carry from chunk to chunk."""

    n_spans: int
    entry: FileEntry
    any_known: bool = False
    n_outside: int = 0
    outside_lines: list[int] = field(default_factory=list)
    running: int | None = None  # clock maximum so far
    prev_behind: bool = False
    n_behind: int = 0
    jump_lines: list[int] = field(default_factory=list)
    s0: int | None = None
    s1: int | None = None
    inside: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.inside = [0] * self.n_spans


def _stream_chunk(
    fr: Frames, st: _FileState, spans: list[tuple[int, int, str]], stream: CanDayStream
) -> None:
    """Clock-jump and overlap rules on one chunk of a file's known frames (file order), then on."""
    if len(fr) == 0:
        return
    st.any_known = True
    far = _outside(st.entry, fr.ts_us)
    if far.any():
        st.outside_lines.extend(int(x) for x in fr.line[far][: max(0, 5 - len(st.outside_lines))])
        st.n_outside += int(far.sum())
        fr = fr.take(~far)
        if len(fr) == 0:
            return
    run = np.maximum.accumulate(fr.ts_us)
    if st.running is not None:
        run = np.maximum(run, st.running)
    behind = fr.ts_us < run - TOLERANCE_US
    st.running = int(run[-1])
    if behind.any():
        prev = np.r_[st.prev_behind, behind[:-1]]
        starts = np.flatnonzero(behind & ~prev)
        st.jump_lines.extend(int(fr.line[j]) for j in starts[: max(0, 5 - len(st.jump_lines))])
        st.n_behind += int(behind.sum())
        fr = fr.take(~behind)
    st.prev_behind = bool(behind[-1])
    if len(fr) == 0:
        return
    lo, hi = int(fr.ts_us.min()), int(fr.ts_us.max())
    st.s0 = lo if st.s0 is None else min(st.s0, lo)
    st.s1 = hi if st.s1 is None else max(st.s1, hi)
    for k, (p0, p1, _) in enumerate(spans):
        inside = (fr.ts_us >= p0) & (fr.ts_us <= p1)
        if inside.any():
            st.inside[k] += int(inside.sum())
            fr = fr.take(~inside)
    stream.push(fr, st.running)


# --------------------------------------------------------------------------------------- GPS
def _join_gps(
    vehicle_dir: Path, config: VehicleConfig, df: pl.LazyFrame, gps: list[FileEntry], log: DayLog
) -> pl.LazyFrame:
    """The day's seconds with the GPS fixes of its side files joined by UTC second (lazy)."""
    nmea = registry.get("nmea")
    assert nmea.read is not None and nmea.schema is not None
    parts = []
    for e in gps:
        g, counts, issues = nmea.read(vehicle_dir / e.name, e.name, vehicle_dir, config.tz)
        log.issues.extend(issues)
        log.files.append(e.name)
        for k, n in counts.items():
            log.extra[k] = log.extra.get(k, 0) + n
        parts.append(g)
    g = pl.concat(parts).lazy() if parts else pl.LazyFrame(schema=nmea.schema)
    g = g.unique("ts_us", keep="first").drop("sog_kmh")
    # one row per second in time order, as each eager join gave (a lazy plan may reorder the rows)
    return df.join(g, on="ts_us", how="left").with_columns(pl.col("gps_fix").fill_null(False)).sort("ts_us")
