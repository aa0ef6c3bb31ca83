"""Print the published coefficient tables (paper layout) from a warehouse file."""

from __future__ import annotations

from pathlib import Path

import duckdb
from rich.console import Console


def print_coefficient_tables(warehouse_path: Path, console: Console) -> None:
    """The fleet tables per year and over all years, as the paper's Tables 1 and 2 lay them out."""
    from pipelines.models.tables import render_year

    if not warehouse_path.exists():
        console.print(f"[yellow]no warehouse at {warehouse_path}[/yellow]")
        return
    with duckdb.connect(str(warehouse_path), read_only=True) as con:
        has = con.execute(
            "SELECT count(*) FROM information_schema.tables WHERE table_name = 'coefficients'"
        ).fetchone()[0]
        coefficients = con.execute("SELECT * FROM coefficients").df() if has else None
    if coefficients is None or coefficients.empty:
        console.print("[yellow]no coefficients were published (too few trips?)[/yellow]")
        return
    fleet = coefficients[coefficients["vehicle_id"].isna()]
    years = sorted({int(y) for y in fleet["year"].dropna()})
    for year in [*years, None]:
        console.print(render_year(coefficients, year, fmt="text"))
