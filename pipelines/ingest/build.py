"""Build one vehicle-day of ``telemetry_1hz`` from every file whose time span overlaps the day."""

from __future__ import annotations

import re
from collections import Counter
from dataclasses import dataclass, field
from datetime import date
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from pipelines.can.decode import DecodedMessage, MessageSpec, decode_message, load_signal_table
from pipelines.ingest.canstream import TOLERANCE_US, CanDayStream, NeedsWholeDay
from pipelines.ingest.config import VehicleConfig
from pipelines.ingest.derive import derive
from pipelines.ingest.discover import CAN_FORMATS, FileEntry, build_index, day_bounds_us
from pipelines.ingest.errors import IngestError, IngestIssue
from pipelines.ingest.frames import Frames, clock_jumps_back, sort_dedupe
from pipelines.ingest.lake import empty_table, to_table
from pipelines.ingest.resample import ANY, MEAN, Agg, last, resample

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
DROP_REASONS = (
    "bad_crc",
    "stuck_counter",
    "corrupt_line",
    "duplicate",
    "out_of_order",
    "sentinel",
    "bad_dlc",
    "overlap",
)


@dataclass
class IngestResult:
    """One vehicle-day: the telemetry table, the partition's report and the issues found."""

    table: pa.Table
    report: dict
    issues: list[IngestIssue] = field(default_factory=list)


@dataclass
class _Acc:
    """Counters gathered while building a day."""

    files: list[str] = field(default_factory=list)
    frames_read: int = 0
    dropped: Counter = field(default_factory=Counter)
    issues: list[IngestIssue] = field(default_factory=list)
    extra: dict = field(default_factory=dict)


def _overlaps(e: FileEntry, lo: int, hi: int) -> bool:
    return e.start_us is not None and e.end_us is not None and e.start_us < hi and e.end_us >= lo


_NAME_DATE = re.compile(r"(\d{4})-?(\d{2})-?(\d{2})")


def _refused(e: FileEntry, day: date) -> IngestIssue | None:
    """An unreadable file is an error of the day its name dates (or of every day, when its name has no
    date), and no concern of the other days.

    Its content gives no time span, so the name is the only clue to the day it was meant for: one empty
    upload dated 2014-02-01 is that day's problem, not the problem of every day of the vehicle.
    """
    named = {m.groups() for m in _NAME_DATE.finditer(e.name)}
    elsewhere = bool(named) and (f"{day:%Y}", f"{day:%m}", f"{day:%d}") not in named
    return None if elsewhere else IngestIssue(e.name, None, "error", f"refused: {e.note}")


def build_telemetry_day(
    vehicle_dir: Path,
    config: VehicleConfig,
    day: date,
    index_path: Path | None = None,
    entries: list[FileEntry] | None = None,
    *,
    engine: str = "stream",
) -> IngestResult:
    """The ``telemetry_1hz`` rows of local day ``day``; never raises on bad input.

    ``entries``: the folder's file index, when the caller builds many days at once (a backfill
    indexes the folder once, not once per day). ``engine``: how CAN bus logs are read, ``stream``
    (vectorised parse, bounded memory; the default) or ``simple`` (regex per line, the whole day in
    memory: the reference the stream is tested against). Both give the same table and report.
    """
    if engine not in ("stream", "simple"):
        raise ValueError(f"engine must be 'stream' or 'simple', not {engine!r}")
    vehicle_dir = Path(vehicle_dir)
    acc = _Acc()
    lo, hi = day_bounds_us(day, config.tz)
    source: str | None = None
    try:
        if entries is None:
            entries = build_index(vehicle_dir, config, index_path)
        for e in entries:
            # Unrecognised, or recognised but unreadable (no span, and a reason): refused, not skipped.
            unusable = e.format is None or (e.start_us is None and e.note is not None)
            if unusable and (issue := _refused(e, day)) is not None:
                acc.issues.append(issue)
        usable = [
            e
            for e in entries
            if e.format is not None
            and (config.format is None or e.format in (config.format, "nmea", "tum_overview"))
        ]
        usable_names = {e.name for e in usable}
        for e in entries:
            if e.format is not None and e.name not in usable_names:
                acc.issues.append(
                    IngestIssue(
                        e.name,
                        None,
                        "warning",
                        f"ignored: {e.format} file but vehicle.toml says format = {config.format}",
                    )
                )
        day_files = [e for e in usable if _overlaps(e, lo, hi)]
        kinds = sorted({e.format for e in day_files if e.format not in ("nmea", "tum_overview")})
        if len(kinds) > 1:
            raise IngestError(
                "(vehicle folder)",
                f"ambiguous: files of formats {kinds} cover {day}; expected one source per vehicle "
                "(keep one, or set format in vehicle.toml)",
            )
        if not kinds:
            df = None
        else:
            source = kinds[0]
            data = [e for e in day_files if e.format == source]
            if source in CAN_FORMATS:
                gps = [e for e in day_files if e.format == "nmea"]
                df = _build_can(vehicle_dir, config, data, gps, acc, source, engine)
            elif source == "tum_i3":
                df = _build_tum(vehicle_dir, data, acc)
            else:
                df = _build_leafspy(vehicle_dir, config, data, acc)
    except IngestError as exc:
        acc.issues.append(exc.issue())
        df = None
    if df is None or df.height == 0:
        table = empty_table()
    else:
        df = df.filter((pl.col("ts_us") >= lo) & (pl.col("ts_us") < hi))
        df = df.with_columns(pl.lit(config.vehicle_id).alias("vehicle_id"), pl.lit(source).alias("source"))
        table = to_table(df, acc.files)
    return IngestResult(table, _report(config, day, source, acc, table), acc.issues)


def _report(config: VehicleConfig, day: date, source: str | None, acc: _Acc, table: pa.Table) -> dict:
    n = table.num_rows
    lapses = int(pa.compute.sum(table["is_lapse"]).as_py() or 0) if n else 0
    longest = float(pa.compute.max(table["lapse_s"]).as_py() or 0.0) if n else 0.0
    no_fix = int(n - (pa.compute.sum(table["gps_fix"]).as_py() or 0)) if n else 0
    return {
        "vehicle_id": config.vehicle_id,
        "date": day.isoformat(),
        "source": source,
        "files_read": acc.files,
        "frames_read": acc.frames_read,
        "frames_dropped": {r: int(acc.dropped.get(r, 0)) for r in DROP_REASONS},
        "seconds_written": n,
        "lapses": lapses,
        "longest_lapse_s": longest,
        "seconds_without_gps_fix": no_fix,
        "issues": {
            "errors": sum(i.severity == "error" for i in acc.issues),
            "warnings": sum(i.severity == "warning" for i in acc.issues),
        },
        **acc.extra,
    }


# ----------------------------------------------------------------------------------------- CAN
def _wrong_car(name: str, id_counts: dict[int, int], dbc_name: str) -> IngestIssue:
    n = sum(id_counts.values())
    top = ", ".join(f"0x{i:X}" for i, _ in sorted(id_counts.items(), key=lambda kv: (-kv[1], kv[0]))[:6])
    return IngestIssue(
        name,
        None,
        "error",
        f"wrong car? {n} CAN frames but none of the messages of {dbc_name} "
        f"(most frequent ids: {top}); expected a Nissan Leaf EV-CAN log "
        "(0x1DB battery, 0x55B SOC, ...) or a vehicle.toml naming the right DBC",
    )


def _id_counts(can_id: np.ndarray) -> dict[int, int]:
    ids, n = np.unique(can_id, return_counts=True)
    return dict(zip(ids.tolist(), n.tolist(), strict=True))


def _clock_warning(name: str, lines: list[int], n_behind: int) -> IngestIssue:
    shown = ", ".join(str(x) for x in lines[:5])
    return IngestIssue(
        name,
        lines[0],
        "warning",
        f"clock jumps back at line(s) {shown}: dropped {n_behind} frames until it "
        "caught up with the time already logged",
    )


def _overlap_warning(name: str, pname: str, o0: int, o1: int, n: int) -> IngestIssue:
    return IngestIssue(
        name,
        None,
        "warning",
        f"covers the same seconds as {pname} ({(o1 - o0) / 1e6:.0f} s overlap): kept {pname}'s "
        f"frames there and dropped {n} of this file",
    )


def _read_frames(
    vehicle_dir: Path, files: list[FileEntry], fmt: str, wanted: np.ndarray, acc: _Acc, dbc_name: str
) -> Frames:
    """The simple path: every file read whole, the day's frames in memory."""
    from pipelines.ingest.readers import read_bus_log

    parts: list[Frames] = []
    spans: list[tuple[int, int, str]] = []
    for e in sorted(files, key=lambda e: (e.start_us or 0, e.name)):
        if fmt == "candump":
            from pipelines.ingest.candump import read_candump

            fr_all, st, issues = read_candump(vehicle_dir / e.name, e.name, None, fast=False)
            counts = {"frames_read": st.frames, "corrupt_line": st.corrupt}
        else:
            fr_all, counts, issues = read_bus_log(vehicle_dir / e.name, e.name, fmt, None)
        acc.issues.extend(issues)
        acc.frames_read += counts.get("frames_read", len(fr_all))
        acc.dropped["corrupt_line"] += counts.get("corrupt_line", 0)
        known = np.isin(fr_all.can_id, wanted)
        if len(fr_all) and not known.any():
            acc.issues.append(_wrong_car(e.name, _id_counts(fr_all.can_id), dbc_name))
            continue
        fr = fr_all.take(known)
        fr.files = [e.name]
        acc.files.append(e.name)
        behind, jumps = clock_jumps_back(fr.ts_us)
        if len(jumps):
            acc.issues.append(_clock_warning(e.name, [int(fr.line[j]) for j in jumps[:5]], int(behind.sum())))
            acc.dropped["out_of_order"] += int(behind.sum())
            fr = fr.take(~behind)
        if len(fr) == 0:
            continue
        s0, s1 = int(fr.ts_us.min()), int(fr.ts_us.max())
        for p0, p1, pname in spans:
            if s0 <= p1 and p0 <= s1:
                o0, o1 = max(s0, p0), min(s1, p1)
                inside = (fr.ts_us >= o0) & (fr.ts_us <= o1)
                acc.issues.append(_overlap_warning(e.name, pname, o0, o1, int(inside.sum())))
                acc.dropped["overlap"] += int(inside.sum())
                fr = fr.take(~inside)
        spans.append((s0, s1, e.name))
        parts.append(fr)
    return Frames.concat(parts)


def _decoded_frame(msg: DecodedMessage, cols: dict[str, str]) -> pl.DataFrame:
    data = {"ts_us": msg.ts_us}
    for sig, col in cols.items():
        data[col] = msg.signals[sig]
    return pl.DataFrame(data).with_columns(pl.col(c).fill_nan(None) for c in cols.values())


def _build_can(
    vehicle_dir: Path,
    config: VehicleConfig,
    files: list[FileEntry],
    gps: list[FileEntry],
    acc: _Acc,
    fmt: str,
    engine: str = "stream",
) -> pl.DataFrame | None:
    table = load_signal_table(config.dbc)
    wanted = np.array(sorted(table), dtype=np.uint32)
    out = None
    if engine == "stream":
        scratch = _Acc()
        try:
            out = _can_seconds_stream(vehicle_dir, files, fmt, wanted, table, scratch, config.dbc.name)
        except NeedsWholeDay:  # files interleave in time: only the whole-day sort is exact
            engine = "simple"
        else:
            acc.files.extend(scratch.files)
            acc.frames_read += scratch.frames_read
            acc.dropped.update(scratch.dropped)
            acc.issues.extend(scratch.issues)
    if engine == "simple":
        out = _can_seconds_simple(vehicle_dir, files, fmt, wanted, table, acc, config.dbc.name)
    if out is None:
        return None
    df, has_can_speed = out
    df = df.with_columns(
        (pl.col("hvac_on") > 0.5).alias("hvac_on"), pl.lit(None, dtype=pl.Int32).alias("source_trip")
    )
    df = _join_gps(vehicle_dir, df, gps, acc)
    return derive(df, cadence_s=1.0, has_can_speed=has_can_speed)


def _no_battery(acc: _Acc) -> None:
    acc.issues.append(
        IngestIssue(
            acc.files[0] if acc.files else "(vehicle folder)",
            None,
            "error",
            "no battery current/voltage frames (0x1DB) survived decoding; cannot compute energy",
        )
    )


def _can_seconds_simple(
    vehicle_dir: Path,
    files: list[FileEntry],
    fmt: str,
    wanted: np.ndarray,
    table: dict[int, MessageSpec],
    acc: _Acc,
    dbc_name: str,
) -> tuple[pl.DataFrame, bool] | None:
    """1 Hz battery and slow-signal columns with the whole day's frames in memory (the reference)."""
    frames = _read_frames(vehicle_dir, files, fmt, wanted, acc, dbc_name)
    if len(frames) == 0:
        return None
    frames, ndup = sort_dedupe(frames)
    acc.dropped["duplicate"] += ndup
    by_signal: dict[str, DecodedMessage] = {}
    kept_ts = []
    for fid, spec in table.items():
        sel = frames.can_id == fid
        if not sel.any():
            continue
        msg = decode_message(spec, frames.ts_us[sel], frames.data[sel], frames.dlc[sel])
        for reason, n in msg.dropped.items():
            acc.dropped[reason] += n
        kept_ts.append(msg.ts_us)
        for sig in msg.signals:
            by_signal[sig] = msg
    battery = by_signal.get("BatteryCurrent")
    if battery is None or "BatteryVoltage" not in battery.signals:
        _no_battery(acc)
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


def _can_seconds_stream(
    vehicle_dir: Path,
    files: list[FileEntry],
    fmt: str,
    wanted: np.ndarray,
    table: dict[int, MessageSpec],
    acc: _Acc,
    dbc_name: str,
) -> tuple[pl.DataFrame, bool] | None:
    """The same columns as :func:`_can_seconds_simple`, streamed file by file, block by block."""
    columns = {
        "BatteryVoltage": ("battery_voltage_v", "mean"),
        "BatteryCurrent": ("battery_current_a", "mean"),
        "_power": ("battery_power_kw", "mean"),
        **{sig: (col, agg.how) for sig, (col, agg) in CAN_SLOW_SIGNALS.items()},
    }
    stream = CanDayStream(table, columns)
    _stream_files(vehicle_dir, files, fmt, wanted, acc, dbc_name, stream)
    acc.dropped.update(stream.dropped())
    bat = stream.sig_msg.get("BatteryCurrent")
    if bat is None or stream.sig_msg.get("BatteryVoltage") != bat or not stream.seen(bat):
        if stream.seen_any():
            _no_battery(acc)
        return None
    df = (
        stream.counts(bat)
        .select("ts_us")
        .join(
            stream.means("BatteryVoltage").rename({"BatteryVoltage": "battery_voltage_v"}),
            on="ts_us",
            how="left",
        )
        .join(
            stream.means("BatteryCurrent").select(
                "ts_us", (-pl.col("BatteryCurrent")).alias("battery_current_a")
            ),
            on="ts_us",
            how="left",
        )
        .join(stream.means("_power").rename({"_power": "battery_power_kw"}), on="ts_us", how="left")
    )
    has_can_speed = False
    for sig, (col, agg) in CAN_SLOW_SIGNALS.items():
        fid = stream.sig_msg.get(sig)
        if fid is None or not stream.seen(fid):
            df = df.with_columns(pl.lit(None, dtype=pl.Float64).alias(col))
            continue
        has_can_speed |= sig == "VehicleSpeed" and stream.kept_frames(fid) > 0
        if agg.how == "last":
            per_sec = stream.lasts(sig).rename({sig: col})
            df = df.join_asof(
                per_sec, on="ts_us", strategy="backward", tolerance=int(agg.max_age_s * 1_000_000)
            )
        else:
            df = df.join(stream.means(sig).rename({sig: col}), on="ts_us", how="left")
    counts = stream.counts().rename({"n": "n_frames"})
    df = df.join(counts, on="ts_us", how="left").sort("ts_us")
    return df, has_can_speed


def _stream_files(
    vehicle_dir: Path,
    files: list[FileEntry],
    fmt: str,
    wanted: np.ndarray,
    acc: _Acc,
    dbc_name: str,
    stream: CanDayStream,
) -> None:
    """Every file's frames into ``stream`` with the simple path's per-file rules, chunk by chunk."""
    from pipelines.ingest.candump import ReadStats, candump_issues, iter_candump
    from pipelines.ingest.readers import read_bus_log

    spans: list[tuple[int, int, str]] = []
    for e in sorted(files, key=lambda e: (e.start_us or 0, e.name)):
        stream.start_file()
        st = _FileState(len(spans))
        path = vehicle_dir / e.name
        if fmt == "candump":
            stats = ReadStats()
            issues: list[IngestIssue] = []
            try:
                for fr in iter_candump(path, stats, wanted):
                    _stream_chunk(fr, st, spans, stream)
            except OSError as exc:
                issues.append(IngestIssue(e.name, None, "error", f"cannot read the file ({exc})"))
            issues.extend(candump_issues(e.name, stats))
            counts = {"frames_read": stats.frames, "corrupt_line": stats.corrupt}
            id_counts = stats.id_counts
        else:  # desktop-tool exports are small: read whole, streamed as one chunk
            fr_all, counts, issues = read_bus_log(path, e.name, fmt, None)
            id_counts = _id_counts(fr_all.can_id) if len(fr_all) else {}
            known = fr_all.take(np.isin(fr_all.can_id, wanted))
            if len(known):
                _stream_chunk(known, st, spans, stream)
        stream.end_file()
        acc.issues.extend(issues)
        acc.frames_read += counts.get("frames_read", 0)
        acc.dropped["corrupt_line"] += counts.get("corrupt_line", 0)
        if not st.any_known:
            if id_counts:
                acc.issues.append(_wrong_car(e.name, id_counts, dbc_name))
            continue
        acc.files.append(e.name)
        if st.n_behind:
            acc.issues.append(_clock_warning(e.name, st.jump_lines, st.n_behind))
            acc.dropped["out_of_order"] += st.n_behind
        if st.s0 is None or st.s1 is None:
            continue
        for (p0, p1, pname), n in zip(spans, st.inside, strict=True):
            if st.s0 <= p1 and p0 <= st.s1:
                acc.issues.append(_overlap_warning(e.name, pname, max(st.s0, p0), min(st.s1, p1), n))
                acc.dropped["overlap"] += n
        spans.append((st.s0, st.s1, e.name))


@dataclass
class _FileState:
    """What the per-file rules carry from chunk to chunk."""

    n_spans: int
    any_known: bool = False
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


def _join_gps(vehicle_dir: Path, df: pl.DataFrame, gps: list[FileEntry], acc: _Acc) -> pl.DataFrame:
    from pipelines.ingest.nmea import GPS_SCHEMA, read_nmea

    parts = []
    for e in gps:
        g, counts, issues = read_nmea(vehicle_dir / e.name, e.name)
        acc.issues.extend(issues)
        acc.files.append(e.name)
        for k, n in counts.items():
            acc.extra[k] = acc.extra.get(k, 0) + n
        parts.append(g)
    g = pl.concat(parts) if parts else pl.DataFrame(schema=GPS_SCHEMA)
    g = g.unique("ts_us", keep="first").drop("sog_kmh")
    return df.join(g, on="ts_us", how="left").with_columns(pl.col("gps_fix").fill_null(False))


# ----------------------------------------------------------------------------------------- TUM
def _build_tum(vehicle_dir: Path, files: list[FileEntry], acc: _Acc) -> pl.DataFrame | None:
    from pipelines.ingest.tum_source import tum_samples

    parts = []
    for e in files:
        try:
            s = tum_samples(vehicle_dir / e.name, vehicle_dir)
        except IngestError as exc:
            acc.issues.append(exc.issue())
            continue
        acc.files.append(e.name)
        acc.frames_read += s.height
        parts.append(s)
    if not parts:
        return None
    raw = pl.concat(parts).sort("ts_us")
    dup = raw.is_duplicated() if raw.height else None
    if dup is not None and dup.any():
        acc.dropped["duplicate"] += int(dup.sum())
        raw = raw.unique(maintain_order=True)
    raw = raw.with_columns(pl.col("elevation_m").alias("alt_m"), pl.col("speed_kmh").alias("speed_can_kmh"))
    aggs = {
        "battery_voltage_v": MEAN,
        "battery_current_a": MEAN,
        "battery_power_kw": MEAN,
        "speed_can_kmh": MEAN,
        "alt_m": MEAN,
        "heater_power_w": MEAN,
        "hvac_on": ANY,
        "source_trip": last(1),
    }
    df = resample(
        raw,
        aggs,
        [(raw.select("ts_us", "soc_pct", "ambient_c"), {"soc_pct": last(10), "ambient_c": last(60)})],
    )
    df = df.with_columns(
        pl.lit(None, dtype=pl.Float64).alias(c)
        for c in ("lat", "lon", "gids", "charge_limit_kw", "discharge_limit_kw")
    )
    df = df.with_columns(pl.lit(False).alias("gps_fix"))
    return derive(df, cadence_s=1.0, has_can_speed=True)


# ------------------------------------------------------------------------------------- Leaf Spy
def _build_leafspy(
    vehicle_dir: Path, config: VehicleConfig, files: list[FileEntry], acc: _Acc
) -> pl.DataFrame | None:
    from pipelines.ingest.leafspy import leafspy_day

    return leafspy_day(vehicle_dir, config, files, acc)
