"""NMEA 0183 side files ($GPRMC + $GPGGA, any talker) to one GPS row per UTC second.

Vectorised: lines are gathered into a zero-padded byte matrix, the XOR checksum between ``$``
and ``*`` is one reduction over it, and fields are split with polars string expressions.
"""

from __future__ import annotations

from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import polars as pl

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.formats.textio import iter_text_chunks

MAX_LINE = 128
_HEXV = np.full(256, 255, dtype=np.int16)
for _i, _c in enumerate(b"0123456789ABCDEF"):
    _HEXV[_c] = _i
for _i, _c in enumerate(b"abcdef"):
    _HEXV[_c] = 10 + _i

GPS_SCHEMA = {
    "ts_us": pl.Int64,
    "lat": pl.Float64,
    "lon": pl.Float64,
    "alt_m": pl.Float64,
    "gps_fix": pl.Boolean,
    "sog_kmh": pl.Float64,
}


def checksum_ok(block: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Rows of a zero-padded (n, w) byte matrix whose ``*hh`` matches the XOR of the body."""
    n, w = block.shape
    is_star = block == 42
    has_star = is_star.any(axis=1)
    star = np.where(has_star, is_star.argmax(axis=1), 0)
    cols = np.arange(w)
    body = (cols[None, :] >= 1) & (cols[None, :] < star[:, None])
    x = np.bitwise_xor.reduce(np.where(body, block, 0), axis=1)
    rows = np.arange(n)
    hi = _HEXV[block[rows, np.minimum(star + 1, w - 1)]]
    lo = _HEXV[block[rows, np.minimum(star + 2, w - 1)]]
    ok = has_star & (star + 3 <= lengths) & (hi < 16) & (lo < 16)
    return ok & ((hi * 16 + lo) == x)


def _ddmm(value: pl.Expr, hemi: pl.Expr) -> pl.Expr:
    v = value.cast(pl.Float64, strict=False)
    deg = (v / 100).floor()
    out = deg + (v - deg * 100) / 60
    return pl.when(hemi.is_in(["S", "W"])).then(-out).otherwise(out)


def _tod_s(expr: pl.Expr) -> pl.Expr:
    """Seconds of the day from ``hhmmss.ss``."""
    return (
        expr.str.slice(0, 2).cast(pl.Int64, strict=False) * 3600
        + expr.str.slice(2, 2).cast(pl.Int64, strict=False) * 60
        + expr.str.slice(4).cast(pl.Float64, strict=False)
    )


def read_nmea(path: Path, name: str) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """One row per UTC second with a sentence: ``ts_us`` (second start), ``lat``, ``lon``, ``alt_m``,
    ``gps_fix``, ``sog_kmh``. Returns (rows, counts, issues); never raises on content."""
    issues: list[IngestIssue] = []
    texts, truncated = [], False
    try:
        for chunk, trunc in iter_text_chunks(path):
            truncated |= trunc
            texts.append(chunk)
    except OSError as exc:
        return pl.DataFrame(schema=GPS_SCHEMA), {}, [IngestIssue(name, None, "error", f"cannot read ({exc})")]
    if truncated:
        issues.append(IngestIssue(name, None, "warning", "gzip stream is truncated: kept the lines before"))
    buf = b"".join(texts)
    arr = np.frombuffer(buf, dtype=np.uint8)
    nl = np.flatnonzero(arr == 10)
    starts = np.r_[0, nl[:-1] + 1] if len(nl) else np.zeros(0, np.int64)
    ends = nl.copy()
    if len(ends):
        ends = ends - ((ends > starts) & (arr[np.maximum(ends - 1, 0)] == 13))
    lengths = np.minimum(ends - starts, MAX_LINE)
    nonblank = (ends - starts) > 0
    idx = starts[:, None] + np.arange(MAX_LINE)
    inside = np.arange(MAX_LINE)[None, :] < lengths[:, None]
    block = np.where(inside, arr[np.minimum(idx, max(len(arr) - 1, 0))], 0).astype(np.uint8)
    is_sentence = (block[:, 0] == 36) & ((ends - starts) <= MAX_LINE) if len(block) else np.zeros(0, bool)
    ok = is_sentence & checksum_ok(block, lengths) if len(block) else is_sentence
    n_bad_sum = int((is_sentence & ~ok).sum())
    n_garbage = int((nonblank & ~is_sentence).sum())
    counts = {"nmea_lines": int(nonblank.sum()), "nmea_bad_checksum": n_bad_sum, "nmea_garbage": n_garbage}
    for what, mask in (
        ("fail the NMEA checksum", is_sentence & ~ok),
        ("are not NMEA sentences", nonblank & ~is_sentence),
    ):
        bad = np.flatnonzero(mask)
        if len(bad):
            shown = ", ".join(str(int(i) + 1) for i in bad[:5])
            issues.append(
                IngestIssue(
                    name,
                    int(bad[0]) + 1,
                    "warning",
                    f"{len(bad)} line(s) {what} and were skipped (lines {shown})",
                )
            )
    good = np.flatnonzero(ok)
    lines = [buf[starts[i] : ends[i]].decode("ascii", "replace") for i in good]
    df = pl.DataFrame({"line": good.astype(np.int64), "s": lines}, schema={"line": pl.Int64, "s": pl.String})
    df = df.with_columns(pl.col("s").str.split("*").list.first().str.split(",").alias("f")).with_columns(
        pl.col("f").list.first().str.slice(3).alias("kind")
    )
    f = pl.col("f").list
    rmc = df.filter(pl.col("kind") == "RMC").select(
        "line",
        _tod_s(f.get(1, null_on_oob=True)).alias("tod"),
        (f.get(2, null_on_oob=True) == "A").alias("valid"),
        _ddmm(f.get(3, null_on_oob=True), f.get(4, null_on_oob=True)).alias("lat"),
        _ddmm(f.get(5, null_on_oob=True), f.get(6, null_on_oob=True)).alias("lon"),
        (f.get(7, null_on_oob=True).cast(pl.Float64, strict=False) * 1.852).alias("sog_kmh"),
        pl.concat_str(
            pl.lit("20"),
            f.get(9, null_on_oob=True).str.slice(4, 2),
            f.get(9, null_on_oob=True).str.slice(2, 2),
            f.get(9, null_on_oob=True).str.slice(0, 2),
        )
        .str.to_date("%Y%m%d", strict=False)
        .alias("date"),
    )
    gga = df.filter(pl.col("kind") == "GGA").select(
        "line",
        _tod_s(f.get(1, null_on_oob=True)).alias("tod"),
        _ddmm(f.get(2, null_on_oob=True), f.get(3, null_on_oob=True)).alias("g_lat"),
        _ddmm(f.get(4, null_on_oob=True), f.get(5, null_on_oob=True)).alias("g_lon"),
        f.get(6, null_on_oob=True).cast(pl.Int64, strict=False).alias("quality"),
        f.get(9, null_on_oob=True).cast(pl.Float64, strict=False).alias("alt_m"),
    )
    epoch = pl.col("date").cast(pl.Datetime("us")).cast(pl.Int64)
    rmc = rmc.drop_nulls(["tod", "date"]).with_columns(
        (epoch + (pl.col("tod") * 1e6).cast(pl.Int64)).alias("t_us")
    )
    # GGA carries no date: take it from the latest RMC before it in the file, a day later when the
    # time of day wrapped past midnight since that RMC.
    dates = rmc.select("line", pl.col("date"), pl.col("tod").alias("rmc_tod")).sort("line")
    gga = (
        gga.drop_nulls("tod")
        .sort("line")
        .join_asof(dates, on="line", strategy="backward")
        .with_columns(
            pl.when(pl.col("tod") < pl.col("rmc_tod") - 43200)
            .then(pl.col("date") + pl.duration(days=1))
            .otherwise(pl.col("date"))
            .alias("date")
        )
        .drop_nulls("date")
        .with_columns((epoch + (pl.col("tod") * 1e6).cast(pl.Int64)).alias("t_us"))
    )
    sec = (pl.col("t_us") // 1_000_000 * 1_000_000).alias("ts_us")
    r = (
        rmc.with_columns(sec)
        .group_by("ts_us")
        .agg(pl.col("valid").last(), pl.col("lat").last(), pl.col("lon").last(), pl.col("sog_kmh").last())
    )
    g = (
        gga.with_columns(sec)
        .group_by("ts_us")
        .agg(pl.col("quality").last(), pl.col("alt_m").last(), pl.col("g_lat").last(), pl.col("g_lon").last())
    )
    out = r.join(g, on="ts_us", how="full", coalesce=True)
    fix = pl.col("valid").fill_null(True) & (pl.col("quality").fill_null(1) > 0)
    fix = fix & (pl.col("valid").is_not_null() | pl.col("quality").is_not_null())
    out = out.with_columns(fix.alias("gps_fix")).select(
        "ts_us",
        pl.when("gps_fix").then(pl.coalesce("lat", "g_lat")).alias("lat"),
        pl.when("gps_fix").then(pl.coalesce("lon", "g_lon")).alias("lon"),
        pl.when("gps_fix").then(pl.col("alt_m")).alias("alt_m"),
        "gps_fix",
        "sog_kmh",
    )
    return out.sort("ts_us").cast(GPS_SCHEMA), counts, issues  # type: ignore[arg-type]


def read(
    path: Path, name: str, vehicle_dir: Path, tz: ZoneInfo
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """:func:`read_nmea` with the registry's reader arguments (NMEA times are UTC: no zone needed)."""
    return read_nmea(path, name)


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """UTC span (µs) of the fixes of a side file (read whole: the files are small)."""
    df, _, _ = read_nmea(path, path.relative_to(vehicle_dir).as_posix())
    return (int(df["ts_us"].min()), int(df["ts_us"].max())) if df.height else (None, None)  # type: ignore[arg-type]


def recognise(path: Path, head: bytes, first_line: str) -> bool:
    """Whether the first lines are NMEA sentences."""
    lines = [ln for ln in head.splitlines()[:20] if ln.strip()]
    return bool(lines) and sum(1 for ln in lines if ln.startswith(b"$GP") or ln.startswith(b"$GN")) >= max(
        1, len(lines) // 2
    )
