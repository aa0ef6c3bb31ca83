"""The coefficient tables in the layout of the paper's Tables 1 and 2, as text (rich or plain) and Markdown.

A table block per model: a header row with the model name, n and adjusted R², then one row per term with
B, SE B, β, P and the average % contribution, in the paper's order and wording.
"""

from __future__ import annotations

import io
import math

import pandas as pd
from rich.console import Console
from rich.table import Table

from pipelines.models.terms import MODEL_TERMS, TERM_LABELS, is_micro, key_mask

MODEL_LABELS = {
    "macro": "Model 1 macro",
    "hybrid": "Model 2 hybrid",
    "micro_2min": "Model 3 micro (2 min)",
    "micro_5min": "Model 3 micro (5 min)",
    "micro_10min": "Model 3 micro (10 min)",
    "extended": "Extended (beyond the paper)",
}

# The paper's Tables 1 and 2 (2013-2014, one vehicle). Table 2's acceleration SEs and the negative
# acceleration's B/contribution are typesetting errors (docs/models.md, "The paper's tables, read closely"): shown, never tested against.
PAPER: dict[str, dict] = {
    "macro": {
        "adj_r2": 0.956,
        "terms": {
            "constant": (1.19e-1, 2.65e-2, None, 4),
            "distance": (1.32e-1, 1.84e-3, 0.83, 78),
            "aero": (5.00e-6, 4.45e-7, 0.11, 6),
            "aux": (1.83e-1, 7.35e-3, 0.14, 7),
            "climb": (3.08e-3, 3.72e-4, 0.23, 26),
            "descent": (-2.54e-3, 3.68e-4, -0.19, -21),
        },
    },
    "hybrid": {
        "adj_r2": 0.968,
        "terms": {
            "constant": (9.24e-2, 2.33e-2, None, 3),
            "distance": (9.36e-2, 2.40e-3, 0.58, 55),
            "kinetic": (1.00e-2, 7.53e-3, 0.16, 18),
            "aero": (5.59e-6, 2.35e-7, 0.24, 15),
            "aux": (1.78e-1, 6.28e-3, 0.14, 7),
            "climb": (2.75e-3, 3.18e-4, 0.21, 23),
            "descent": (-2.59e-3, 3.15e-4, -0.20, -22),
        },
    },
    "micro_2min": {
        "adj_r2": 0.89,
        "terms": {
            "constant": (3.38e-2, 1.49e-3, None, 18),
            "distance": (6.43e-2, 1.80e-3, 0.35, 35),
            "kinetic_pos": (3.14e-3, 3.81e-3, 0.52, 59),
            "kinetic_neg": (1.98e-3, 3.87e-3, 0.33, -136),
            "aero": (7.85e-6, 1.58e-7, 0.41, 17),
            "aux": (1.94e-2, 3.44e-3, 0.22, 9),
            "climb": (1.05e-3, 4.01e-5, 0.12, 11),
            "descent": (-1.16e-3, 3.99e-5, -0.13, -12),
        },
    },
}

COLUMNS = ["", "n", "Adjusted R²", "B", "SE B", "β", "P", "Avg. % Contribution"]


def _e(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)) or pd.isna(v):
        return ""
    return f"{v:.2E}".replace("E-0", "E-").replace("E+0", "E").replace("E+", "E")


def _p(v) -> str:
    if v is None or pd.isna(v):
        return ""
    return "<0.001" if v < 0.001 else f"{v:.3f}"


def _f(v, fmt: str) -> str:
    return "" if v is None or pd.isna(v) else format(v, fmt)


def paper_rows(
    coefficients: pd.DataFrame,
    *,
    year: int | None,
    vehicle_id: str | None = None,
    models: tuple[str, ...] | None = None,
) -> list[list[str]]:
    """Rows (strings) of the paper-layout table for one year (None = all years) and vehicle (None = fleet).

    A fit whose status is not ``ok`` shows its status and reason in the header row instead of passing as
    sound; a term that could not be estimated shows "not estimable". Micro fits show the trip-clustered
    SE and P (segments of one trip share their errors, so the classical ones are too small), marked
    in the header row; the classical ones stay in the ``coefficients`` table.
    """
    c = coefficients[key_mask(coefficients, "year", year) & key_mask(coefficients, "vehicle_id", vehicle_id)]
    rows: list[list[str]] = []
    for model in models or tuple(MODEL_TERMS):
        m = c[c["model"] == model].set_index("term")
        if m.empty:
            continue
        first = m.iloc[0]
        header = MODEL_LABELS[model]
        clustered = (
            is_micro(model)
            and {"se_cluster", "p_value_cluster"} <= set(m.columns)
            and bool(m["se_cluster"].notna().any())
        )
        if clustered:
            header += " (SE, P clustered by trip)"
        if first["status"] != "ok":
            header += f"  [{first['status']}: {first['why']}]"
        rows.append([header, str(int(first["n"])), _f(first["adj_r2"], ".3f"), "", "", "", "", ""])
        for term in MODEL_TERMS[model]:
            if term not in m.index:
                continue
            r = m.loc[term]
            if r["b"] is None or pd.isna(r["b"]):
                rows.append([f"  {TERM_LABELS[term]}", "", "", "not estimable", "", "", "", ""])
                continue
            rows.append(
                [
                    f"  {TERM_LABELS[term]}",
                    "",
                    "",
                    _e(r["b"]),
                    _e(r["se_cluster"] if clustered else r["se"]),
                    _f(r["beta"], ".2f"),
                    _p(r["p_value_cluster"] if clustered else r["p_value"]),
                    _f(r["contribution_pct"], ".0f") + ("%" if pd.notna(r["contribution_pct"]) else ""),
                ]
            )
    return rows


def paper_reference_rows(models: tuple[str, ...] = ("macro", "hybrid", "micro_2min")) -> list[list[str]]:
    """The paper's own Tables 1 and 2 in the same layout (n is not given in the paper)."""
    rows: list[list[str]] = []
    for model in models:
        ref = PAPER[model]
        rows.append([MODEL_LABELS[model] + " (paper)", "", f"{ref['adj_r2']:.3f}", "", "", "", "", ""])
        for term in MODEL_TERMS[model]:
            b, se, beta, pct = ref["terms"][term]
            rows.append(
                [f"  {TERM_LABELS[term]}", "", "", _e(b), _e(se), _f(beta, ".2f"), "<0.001", f"{pct}%"]
            )
    return rows


def render_markdown(rows: list[list[str]], title: str | None = None) -> str:
    """A Markdown table of paper-layout rows."""
    out = io.StringIO()
    if title:
        out.write(f"**{title}**\n\n")
    out.write("| " + " | ".join(COLUMNS) + " |\n")
    out.write("|" + "|".join(["---"] + ["---:"] * (len(COLUMNS) - 1)) + "|\n")
    for r in rows:
        cells = [c.replace("|", "\\|") for c in r]
        if not r[1] and not r[2]:
            cells[0] = cells[0].strip()
        else:
            cells[0] = f"**{cells[0]}**"
        out.write("| " + " | ".join(cells) + " |\n")
    return out.getvalue()


def render_text(
    rows: list[list[str]], title: str | None = None, *, rich: bool = False, width: int = 120
) -> str:
    """The table as plain fixed-width text, or (``rich=True``) as a rich table rendered to text."""
    if rich:
        table = Table(title=title, show_lines=False)
        for i, col in enumerate(COLUMNS):
            table.add_column(col, justify="left" if i == 0 else "right")
        for r in rows:
            style = "bold" if (r[1] or r[2]) else None
            table.add_row(*r, style=style)
        console = Console(file=io.StringIO(), width=width, force_terminal=False, color_system=None)
        console.print(table)
        return console.file.getvalue()
    widths = [
        max(len(COLUMNS[i]), *(len(r[i]) for r in rows)) if rows else len(COLUMNS[i])
        for i in range(len(COLUMNS))
    ]
    line = lambda cells: "  ".join(  # noqa: E731
        c.ljust(widths[i]) if i == 0 else c.rjust(widths[i]) for i, c in enumerate(cells)
    )
    parts = [title] if title else []
    parts += [line(COLUMNS), "-" * (sum(widths) + 2 * (len(widths) - 1))]
    parts += [line(r) for r in rows]
    return "\n".join(parts) + "\n"


def render_year(
    coefficients: pd.DataFrame, year: int | None, *, vehicle_id: str | None = None, fmt: str = "text"
) -> str:
    """Convenience: the whole table for one year as ``text``, ``rich`` or ``markdown``."""
    who = "fleet" if vehicle_id is None else vehicle_id
    title = f"Multiple linear regression results, {'all years' if year is None else year}, {who}"
    rows = paper_rows(coefficients, year=year, vehicle_id=vehicle_id)
    if fmt == "markdown":
        return render_markdown(rows, title)
    return render_text(rows, title, rich=fmt == "rich")
