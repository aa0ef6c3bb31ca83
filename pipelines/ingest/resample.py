"""Samples at their own rates to a UTC 1-second grid.

Only seconds that hold a real sample of the primary (battery) stream become rows. Per column
either the mean of the samples in the second or the last value with a maximum age (the value
of the latest sample before the end of the second, if it is not older than the age limit).
Power is averaged per sample (mean of V·I), never formed from mean V and mean I.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

US = 1_000_000


@dataclass(frozen=True)
class Agg:
    """How one column is resampled: ``mean``, ``last`` (with ``max_age_s``) or ``any``."""

    how: str
    max_age_s: float = 0.0


MEAN = Agg("mean")
ANY = Agg("any")


def last(max_age_s: float) -> Agg:
    """Last value not older than ``max_age_s`` at the end of the second."""
    return Agg("last", max_age_s)


def second_of(ts_us: pl.Expr) -> pl.Expr:
    """Start of the UTC second holding ``ts_us`` (µs)."""
    return (ts_us // US) * US


def resample(
    primary: pl.DataFrame, primary_aggs: dict[str, Agg], others: list[tuple[pl.DataFrame, dict[str, Agg]]]
) -> pl.DataFrame:
    """One row per second of ``primary`` (columns ``ts_us`` + those in ``primary_aggs``), other
    streams joined onto those seconds. Returns ``ts_us`` (second start, µs) and ``n_frames``
    (samples of the primary stream in the second) plus every aggregated column."""
    base = _aggregate(primary, primary_aggs).sort("ts_us")
    counts = primary.group_by(second_of(pl.col("ts_us")).alias("ts_us")).agg(pl.len().alias("n_frames"))
    base = base.join(counts, on="ts_us", how="left")
    for df, aggs in others:
        if df.height == 0:
            base = base.with_columns(pl.lit(None, dtype=pl.Float64).alias(c) for c in aggs)
            continue
        means = {c: a for c, a in aggs.items() if a.how in ("mean", "any")}
        if means:
            base = base.join(_aggregate(df, means), on="ts_us", how="left")
        for c, a in aggs.items():
            if a.how != "last":
                continue
            per_sec = (
                df.select("ts_us", c)
                .drop_nulls(c)
                .group_by(second_of(pl.col("ts_us")).alias("ts_us"))
                .agg(pl.col(c).sort_by("ts_us").last())
                .sort("ts_us")
            )
            base = base.join_asof(per_sec, on="ts_us", strategy="backward", tolerance=int(a.max_age_s * US))
    return base.sort("ts_us")


def _aggregate(df: pl.DataFrame, aggs: dict[str, Agg]) -> pl.DataFrame:
    exprs = []
    for c, a in aggs.items():
        if a.how == "mean":
            exprs.append(pl.col(c).mean())
        elif a.how == "any":
            exprs.append(pl.col(c).any())
        else:
            exprs.append(pl.col(c).drop_nulls().last())
    return df.group_by(second_of(pl.col("ts_us")).alias("ts_us")).agg(exprs)
