"""Find the one published fit a prediction uses: a row of ``fits`` (warehouse) or of ``fits.parquet``.

A fit is chosen by its key (model, year, vehicle): ``year`` None = the all-years fit, ``vehicle`` None = the
fleet-pooled fit, exactly as ``fits`` stores them (NULL). Nothing but that row is read: a prediction made
from it is the prediction the model stage made (see :mod:`pipelines.models.predict`).
"""

from __future__ import annotations

from pathlib import Path

import duckdb
import pandas as pd

from pipelines.models.published import PublishedFit
from pipelines.models.terms import MODELS, fit_key_mask, key_mask

__all__ = ["FitNotUsableError", "describe_key", "load_fit", "read_fits"]


class FitNotUsableError(ValueError):
    """The requested fit does not exist or cannot predict (``not_estimable``); the message says why."""


def describe_key(model: str, year: int | None, vehicle: str | None) -> str:
    """Human-readable fit key, e.g. ``macro, year 2013, fleet``."""
    y = "all years" if year is None else f"year {year}"
    v = "fleet" if vehicle is None else f"vehicle {vehicle}"
    return f"{model}, {y}, {v}"


def read_fits(
    home: Path | str | None = None, coefficients: Path | str | None = None
) -> tuple[pd.DataFrame, str]:
    """All published fits and a description of where they came from.

    Exactly one source: ``home`` (reads ``HOME/warehouse.duckdb`` read-only, table ``fits``) or
    ``coefficients`` (the published ``fits.parquet``, for users without the warehouse).
    """
    if (home is None) == (coefficients is None):
        raise ValueError("give exactly one source: --home HOME or --coefficients PATH (fits.parquet)")
    if coefficients is not None:
        path = Path(coefficients)
        if not path.is_file():
            raise FileNotFoundError(
                f"--coefficients {path}: no such file (expected HOME/published/fits.parquet)"
            )
        try:
            frame = pd.read_parquet(path)
        except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
            raise ValueError(f"--coefficients {path}: not a readable Parquet file ({exc})") from None
        source = str(path)
    else:
        path = Path(home) / "warehouse.duckdb"  # type: ignore[arg-type]
        if not path.is_file():
            raise FileNotFoundError(f"--home {home}: no warehouse.duckdb there (run `ev-energy run` first)")
        con = duckdb.connect(str(path), read_only=True)
        try:
            tables = {r[0] for r in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
            if "fits" not in tables:
                raise ValueError(f"{path}: no table fits (the model stage has not run on this warehouse)")
            frame = con.execute("SELECT * FROM fits").df()
        finally:
            con.close()
        source = f"{path} (table fits)"
    missing = {"model", "year", "vehicle_id", "status", "params_json", "cov_json", "sigma2", "df"} - set(
        frame.columns
    )
    if missing:
        raise ValueError(f"{source}: not a fits table, columns {sorted(missing)} missing")
    return frame, source


def load_fit(
    model: str,
    year: int | None = None,
    vehicle: str | None = None,
    *,
    home: Path | str | None = None,
    coefficients: Path | str | None = None,
    fits: pd.DataFrame | None = None,
) -> PublishedFit:
    """The published fit of ``(model, year, vehicle)``, decoded from its ``fits`` row.

    Source: ``fits`` (an already loaded frame), else ``home`` or ``coefficients`` (see :func:`read_fits`).
    Where it came from is in ``extra["source"]``. Raises :class:`FitNotUsableError` when the key is absent (listing what is
    there) or the fit is ``not_estimable`` (with the fit's ``why``).
    """
    if model not in MODELS:
        raise ValueError(f"--model {model!r}: not a model; choose one of {', '.join(MODELS)}")
    if fits is None:
        fits, source = read_fits(home, coefficients)
    else:
        source = "given fits frame"
    key = describe_key(model, year, vehicle)
    rows = fits[fit_key_mask(fits, model, year, vehicle)]
    if rows.empty:
        have = fits[key_mask(fits, "model", model)]
        years = sorted({int(y) for y in have["year"].dropna()})
        vehicles = sorted({str(v) for v in have["vehicle_id"].dropna()})
        raise FitNotUsableError(
            f"no published fit for {key} in {source}; {model} fits exist for years "
            f"{years or 'none'} (and all years) and vehicles {vehicles or 'none'} (and the fleet)"
        )
    row = rows.iloc[0].to_dict()
    if row["status"] == "not_estimable":
        raise FitNotUsableError(
            f"the fit {key} is not estimable, nothing was published: {row.get('why') or ''}"
        )
    row["year"] = year  # NULL-ness as asked (pandas turns NULL into NaN/NA)
    row["vehicle_id"] = vehicle
    row["source"] = source
    return PublishedFit.from_row(row)
