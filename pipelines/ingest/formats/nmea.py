"""NMEA 0183 side files ($GPRMC + $GPGGA, any talker) to one GPS row per UTC second.

The lines, their XOR checksums (between ``$`` and ``*``) and the fields read are parsed by a compiled
scan (``nmea_scan.py``), one pass over the bytes; the reference (``fast=False``, and any file with a
field the scan leaves to polars) gathers the lines into a zero-padded byte matrix, takes the checksum
as one reduction over it and splits the fields with polars string expressions. Fixes per second are
then one polars query either way.
"""

from __future__ import annotations

from pathlib import Path
from zoneinfo import ZoneInfo

import numpy as np
import polars as pl

from pipelines.ingest.errors import IngestIssue
from pipelines.ingest.formats import nmea_scan as scan
from pipelines.ingest.formats.textio import iter_text_chunks
from pipelines.ingest.frames import index_in

MAX_LINE = scan.MAX_LINE
_HEXV = scan.HEXV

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


def _ddmm(value: pl.Expr, neg: pl.Expr) -> pl.Expr:
    """Degrees from ``dddmm.mmmm`` (a number), negative where ``neg`` (the hemisphere is S or W)."""
    deg = (value / 100).floor()
    out = deg + (value - deg * 100) / 60
    return pl.when(neg).then(-out).otherwise(out)


def _tod_s(expr: pl.Expr) -> pl.Expr:
    """Seconds of the day from ``hhmmss.ss``."""
    return (
        expr.str.slice(0, 2).cast(pl.Int64, strict=False) * 3600
        + expr.str.slice(2, 2).cast(pl.Int64, strict=False) * 60
        + expr.str.slice(4).cast(pl.Float64, strict=False)
    )


def line_status(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each line's status (``nmea_scan.BLANK``, ``GOOD``, ``BAD_CHECKSUM``, ``GARBAGE``) and its
    (start, end) in ``arr``, in numpy: the reference of the compiled scan (``tests/ingest/test_nmea.py``)."""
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
    status = np.full(len(starts), scan.BLANK, np.uint8)
    status[ok] = scan.GOOD
    status[is_sentence & ~ok] = scan.BAD_CHECKSUM
    status[nonblank & ~is_sentence] = scan.GARBAGE
    return status, starts, ends


def _fields_polars(
    buf: bytes, starts: np.ndarray, ends: np.ndarray, good: np.ndarray
) -> tuple[pl.LazyFrame, ...]:
    """The RMC and GGA fields of the good lines by polars string expressions (the reference)."""
    lines = [buf[starts[i] : ends[i]].decode("ascii", "replace") for i in good]
    df = pl.DataFrame({"line": good.astype(np.int64), "s": lines}, schema={"line": pl.Int64, "s": pl.String})
    df = (
        df.lazy()
        .with_columns(pl.col("s").str.split("*").list.first().str.split(",").alias("f"))
        .with_columns(pl.col("f").list.first().str.slice(3).alias("kind"))
    )
    f = pl.col("f").list

    def num(i: int) -> pl.Expr:
        return f.get(i, null_on_oob=True).cast(pl.Float64, strict=False)

    def neg(i: int) -> pl.Expr:
        return f.get(i, null_on_oob=True).is_in(["S", "W"])

    rmc = df.filter(pl.col("kind") == "RMC").select(
        "line",
        _tod_s(f.get(1, null_on_oob=True)).alias("tod"),
        (f.get(2, null_on_oob=True) == "A").alias("valid"),
        _ddmm(num(3), neg(4)).alias("lat"),
        _ddmm(num(5), neg(6)).alias("lon"),
        (num(7) * 1.852).alias("sog_kmh"),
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
        _ddmm(num(2), neg(3)).alias("g_lat"),
        _ddmm(num(4), neg(5)).alias("g_lon"),
        f.get(6, null_on_oob=True).cast(pl.Int64, strict=False).alias("quality"),
        num(9).alias("alt_m"),
    )
    return rmc, gga


def _fixes(rmc: pl.LazyFrame, gga: pl.LazyFrame) -> pl.DataFrame:
    """One row per UTC second from the reference's RMC and GGA fields, as one polars query (the
    compiled scan's rows come from :func:`_fixes_scanned`, the same rows in numpy)."""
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
    return out.sort("ts_us").cast(GPS_SCHEMA).collect()  # type: ignore[arg-type]


def _read_text(path: Path) -> tuple[bytes, bool]:
    """The file's whole lines (gunzipped) and whether its gzip stream was cut; raises ``OSError``."""
    texts, truncated = [], False
    for chunk, trunc in iter_text_chunks(path):
        truncated |= trunc
        texts.append(chunk)
    return b"".join(texts), truncated


def read_nmea(
    path: Path, name: str, fast: bool = True
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """One row per UTC second with a sentence: ``ts_us`` (second start), ``lat``, ``lon``, ``alt_m``,
    ``gps_fix``, ``sog_kmh``. Returns (rows, counts, issues); never raises on content.

    ``fast`` reads the lines and fields with the compiled scan (``nmea_scan.py``); ``fast=False``
    with numpy and polars string expressions, the reference (also taken for a file with a field the
    scan does not parse). Both give the same rows, counts and issues.
    """
    issues: list[IngestIssue] = []
    try:
        buf, truncated = _read_text(path)
    except OSError as exc:
        return pl.DataFrame(schema=GPS_SCHEMA), {}, [IngestIssue(name, None, "error", f"cannot read ({exc})")]
    if truncated:
        issues.append(IngestIssue(name, None, "warning", "gzip stream is truncated: kept the lines before"))
    arr = np.frombuffer(buf, dtype=np.uint8)
    scanned = scan.scan(arr) if fast else None
    if scanned is not None and scanned[-1] < 0:
        status = scanned[0]
    else:  # the reference, or a field only polars reads: the lines' status from numpy too
        scanned = None
        status, starts, ends = line_status(arr)
    counts = {
        "nmea_lines": int(np.count_nonzero(status != scan.BLANK)),
        "nmea_bad_checksum": int(np.count_nonzero(status == scan.BAD_CHECKSUM)),
        "nmea_garbage": int(np.count_nonzero(status == scan.GARBAGE)),
    }
    for what, code in (
        ("fail the NMEA checksum", scan.BAD_CHECKSUM),
        ("are not NMEA sentences", scan.GARBAGE),
    ):
        bad = np.flatnonzero(status == code)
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
    if scanned is not None:
        return _fixes_scanned(*scanned[2:6]), counts, issues
    rmc, gga = _fields_polars(buf, starts, ends, np.flatnonzero(status == scan.GOOD))
    return _fixes(rmc, gga), counts, issues


def read(
    path: Path, name: str, vehicle_dir: Path, tz: ZoneInfo
) -> tuple[pl.DataFrame, dict[str, int], list[IngestIssue]]:
    """:func:`read_nmea` with the registry's reader arguments (NMEA times are UTC: no zone needed)."""
    return read_nmea(path, name)


def span(path: Path, vehicle_dir: Path, tz: ZoneInfo) -> tuple[int | None, int | None]:
    """UTC span (µs) of the fixes of a side file: the first and last second :func:`read_nmea` gives,
    found from the compiled scan's fields alone (the index dates every upload, and the fixes' query
    cost more than the scan)."""
    try:
        buf, _ = _read_text(path)
    except OSError:
        return None, None  # as read_nmea: no rows
    _, _, kind, fval, ival, inull, odd = scan.scan(np.frombuffer(buf, dtype=np.uint8))
    if odd >= 0:  # a field only polars reads: the rows themselves
        df, _, _ = read_nmea(path, path.relative_to(vehicle_dir).as_posix())
        return (int(df["ts_us"].min()), int(df["ts_us"].max())) if df.height else (None, None)  # type: ignore[arg-type]
    secs = fix_seconds(kind, fval, ival, inull)
    return (int(secs.min()), int(secs.max())) if len(secs) else (None, None)


def _dated(kind: np.ndarray, fval: np.ndarray, ival: np.ndarray, inull: np.ndarray) -> tuple[np.ndarray, ...]:
    """The compiled scan's RMC and GGA rows that :func:`_fixes` dates (masks), and each row's UTC second
    (µs; meaningless elsewhere): an RMC by its own date, a GGA by the latest dated RMC before it, a day
    later if the time of day wrapped since."""
    n = len(kind)
    rows = np.arange(n)
    tod = fval[:, scan.F_TOD]
    has_tod = ~np.isnan(tod)
    rmc = (kind == scan.RMC) & has_tod & ~inull[:, scan.I_DATE]
    latest = np.maximum.accumulate(np.where(rmc, rows, -1)) if n else np.zeros(0, np.int64)
    gga = (kind == scan.GGA) & has_tod & (latest >= 0)
    src = np.where(rmc, rows, np.maximum(latest, 0))
    wrapped = gga & (tod < tod[src] - 43200)
    with np.errstate(invalid="ignore"):  # undated rows' NaN times: not kept
        t_us = (ival[src, scan.I_DATE] + wrapped) * 86_400_000_000 + np.where(has_tod, tod * 1e6, 0).astype(
            np.int64
        )
    return rmc, gga, t_us // 1_000_000 * 1_000_000


def fix_seconds(kind: np.ndarray, fval: np.ndarray, ival: np.ndarray, inull: np.ndarray) -> np.ndarray:
    """The UTC second (µs) of every dated RMC and GGA of the compiled scan, as :func:`_fixes` dates them."""
    rmc, gga, secs = _dated(kind, fval, ival, inull)
    return secs[rmc | gga]


def _last_per_second(keep: np.ndarray, secs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(seconds, row of the last kept row in each), seconds ascending: a group-by's ``last``."""
    rows = np.flatnonzero(keep)
    order = np.argsort(secs[rows], kind="stable")
    s = secs[rows][order]
    last = np.r_[s[1:] != s[:-1], True] if len(s) else np.zeros(0, bool)
    return s[last], rows[order][last]


def _row_at(ts: np.ndarray, secs: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """For each second of ``ts``, the row of ``rows`` (one per second of ``secs``, ascending), or -1."""
    at = index_in(ts, secs)
    return np.where(at >= 0, rows[at], -1) if len(rows) else at


def _ddmm_np(value: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """:func:`_ddmm` in numpy, the same operations on doubles, so the same values: polars divides a
    column by a number as a product with its reciprocal (x / 60 and x * (1 / 60) differ in the last
    bit for a few per cent of the values), so that is what is done here."""
    deg = np.floor(value * (1 / 100))
    out = deg + (value - deg * 100) * (1 / 60)
    return np.where(neg, -out, out)


def _fixes_scanned(kind: np.ndarray, fval: np.ndarray, ival: np.ndarray, inull: np.ndarray) -> pl.DataFrame:
    """:func:`_fixes` of the compiled scan's fields in numpy, the same rows: its polars query (a dozen
    steps of a fixed 0.3-1 ms each on a few thousand rows) cost more than the scan."""
    rmc, gga, secs = _dated(kind, fval, ival, inull)
    r_sec, r_rows = _last_per_second(rmc, secs)
    g_sec, g_rows = _last_per_second(gga, secs)
    ts = np.union1d(r_sec, g_sec)
    if not len(ts):
        return pl.DataFrame(schema=GPS_SCHEMA)
    r, g = _row_at(ts, r_sec, r_rows), _row_at(ts, g_sec, g_rows)  # -1: none (its values masked below)

    def floats(rows: np.ndarray, col: int) -> np.ndarray:
        return np.where(rows >= 0, fval[rows, col], np.nan)

    def degrees(rows: np.ndarray, col: int, neg: int) -> np.ndarray:
        return _ddmm_np(floats(rows, col), ival[rows, neg] == 1)

    valid_known = (r >= 0) & ~inull[r, scan.I_VALID]
    quality_known = (g >= 0) & ~inull[g, scan.I_QUALITY]
    valid = np.where(valid_known, ival[r, scan.I_VALID] == 1, True)  # fill_null(True)
    good_quality = np.where(quality_known, ival[g, scan.I_QUALITY] > 0, True)  # fill_null(1) > 0
    fix = valid & good_quality & (valid_known | quality_known)
    lat, lon = degrees(r, scan.F_LAT, scan.I_LAT_NEG), degrees(r, scan.F_LON, scan.I_LON_NEG)
    lat = np.where(np.isnan(lat), degrees(g, scan.F_LAT, scan.I_LAT_NEG), lat)  # coalesce
    lon = np.where(np.isnan(lon), degrees(g, scan.F_LON, scan.I_LON_NEG), lon)
    return pl.DataFrame(
        {
            "ts_us": ts,
            "lat": pl.Series(np.where(fix, lat, np.nan), nan_to_null=True),
            "lon": pl.Series(np.where(fix, lon, np.nan), nan_to_null=True),
            "alt_m": pl.Series(np.where(fix, floats(g, scan.F_ALT), np.nan), nan_to_null=True),
            "gps_fix": fix,
            "sog_kmh": pl.Series(floats(r, scan.F_SOG) * 1.852, nan_to_null=True),
        },
        schema=GPS_SCHEMA,
    )


def recognise(path: Path, head: bytes, first_line: str) -> bool:
    """Whether the first lines are NMEA sentences."""
    lines = [ln for ln in head.splitlines()[:20] if ln.strip()]
    return bool(lines) and sum(1 for ln in lines if ln.startswith(b"$GP") or ln.startswith(b"$GN")) >= max(
        1, len(lines) // 2
    )
