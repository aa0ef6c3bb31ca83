"""The model report: one self-contained HTML file (figures inlined as base64 PNG) and Dagster metadata.

``build_report`` returns the HTML text; ``figures_markdown`` returns Markdown snippets with inlined PNGs
for ``MetadataValue.md`` in the Dagster UI. Both take the published tables only, so the report can be
rebuilt from the warehouse without refitting.
"""

from __future__ import annotations

import html
from collections.abc import Mapping

import pandas as pd

from pipelines.models.physics import physics_checks
from pipelines.models.tables import COLUMNS, paper_reference_rows, paper_rows
from pipelines.models.terms import with_year
from pipelines.report import figures as F
from pipelines.vehicles import PAPER_MASS_KG

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
td,th{border-bottom:1px solid #ddd;padding:3px 8px;text-align:right}
td:first-child,th:first-child{text-align:left}
tr.model td{font-weight:bold;background:#f4f4f4}
.pair{display:flex;gap:2em;flex-wrap:wrap}
.warn{color:#a40}
img{max-width:100%}
caption{caption-side:top;text-align:left;font-weight:bold;padding:4px 0}
"""


def _paper_html(rows: list[list[str]], caption: str) -> str:
    out = [f"<table><caption>{html.escape(caption)}</caption><tr>"]
    out += [f"<th>{html.escape(c)}</th>" for c in COLUMNS] + ["</tr>"]
    for r in rows:
        cls = ' class="model"' if (r[1] or r[2]) else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
    return "".join(out) + "</table>"


def _img(png_base64: str, alt: str) -> str:
    return f'<figure><img alt="{html.escape(alt)}" src="data:image/png;base64,{png_base64}"/></figure>'


def _frame_html(frame: pd.DataFrame, caption: str, floatfmt: str = "{:.3g}") -> str:
    if frame is None or frame.empty:
        return f"<p>{html.escape(caption)}: nothing to show.</p>"
    body = frame.to_html(index=False, float_format=lambda v: floatfmt.format(v), na_rep="", border=0)
    return f"<h3>{html.escape(caption)}</h3>{body}"


def report_figures(
    outputs, trips: pd.DataFrame, segments: pd.DataFrame | None, telemetry: pd.DataFrame | None = None
) -> dict[str, object]:
    """All report figures by name (matplotlib Figures; the caller converts or closes them)."""
    p = outputs.predictions
    figs: dict[str, object] = {}
    if len(p):
        figs["interval_width"] = F.interval_width(p)
        for model in ("macro", "hybrid", "micro_2min"):
            figs[f"rel_error_{model}"] = F.relative_error_vs_energy(p, model)
        figs["error_histograms_in_sample"] = F.error_histograms(p)
        if (p["method"] == "year_ahead").any():
            figs["error_histograms_year_ahead"] = F.error_histograms(p, method="year_ahead")
    figs["term_shares_macro"] = F.term_shares(outputs.fits, trips, "macro")
    if "regen_share" in trips:
        figs["regen_share"] = F.regen_share(trips)
    if telemetry is not None and len(telemetry):
        figs["four_quadrants"] = F.four_quadrants(telemetry)
    if "cmf" in trips:
        figs["cmf"] = F.cmf_histograms(trips, segments)
    return figs


def report_pngs(outputs, trips, segments=None, telemetry=None) -> dict[str, str]:
    """Every report figure rendered once, as base64 PNG: the HTML report and the UI share them."""
    return {
        name: F.to_png_base64(fig)
        for name, fig in report_figures(outputs, trips, segments, telemetry).items()
    }


def figures_markdown(
    outputs, trips, segments=None, telemetry=None, *, pngs: dict[str, str] | None = None
) -> dict[str, str]:
    """Figure name → Markdown with the PNG inlined (for Dagster ``MetadataValue.md``)."""
    pngs = report_pngs(outputs, trips, segments, telemetry) if pngs is None else pngs
    return {name: f"![{name}](data:image/png;base64,{png})" for name, png in pngs.items()}


def build_report(
    outputs,
    trips: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    telemetry: pd.DataFrame | None = None,
    mass_kg: float | Mapping[str, float] = PAPER_MASS_KG,
    title: str = "EV energy consumption models",
    pngs: dict[str, str] | None = None,
) -> str:
    """The report as one self-contained HTML document.

    Args:
        outputs: :class:`pipelines.models.ModelOutputs` (or anything with the same table attributes).
        trips, segments: the tables the fits used (for per-trip shares, regen share and CMF).
        telemetry: optional 1 Hz rows with ``accel_mps2`` and ``battery_power_kw`` (four quadrants).
        mass_kg: vehicle mass for the climb-efficiency check.
        pngs: the figures from :func:`report_pngs`, when the caller also needs them elsewhere.
    """
    trips = with_year(trips)
    c, fits = outputs.coefficients, outputs.fits
    prov = fits.iloc[0] if len(fits) else {}
    years = sorted(int(y) for y in c["year"].dropna().unique()) if len(c) else []
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"]
    parts += [f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    parts.append(
        "<p>Multiple linear regression of battery energy per trip after De Cauwer et al., Energies 2015 "
        "(macro, hybrid and micro models). "
        f"Run <code>{html.escape(str(prov.get('run_id', '')))}</code>, code "
        f"<code>{html.escape(str(prov.get('code_version', '')))}</code>, data "
        f"{html.escape(str(trips['date'].min()))} to {html.escape(str(trips['date'].max()))}, "
        f"{len(trips)} trips, {trips['vehicle_id'].nunique()} vehicle(s).</p>"
    )
    bad = fits[fits["status"] != "ok"] if len(fits) else fits
    if len(bad):
        parts.append(
            _frame_html(bad[["model", "year", "vehicle_id", "status", "why"]], "Fits not published as sound")
        )

    parts.append("<h2>Coefficients in the paper's layout</h2>")
    for year in [*years, None]:
        rows = paper_rows(c, year=year)
        parts.append(_paper_html(rows, f"{'All years' if year is None else year}, fleet"))
    parts.append("<h2>Ours beside the paper's Tables 1 and 2</h2><div class='pair'>")
    parts.append(
        _paper_html(
            paper_rows(c, year=None, models=("macro", "hybrid", "micro_2min")), "This data, all years"
        )
    )
    parts.append(_paper_html(paper_reference_rows(), "De Cauwer et al. 2015, Tables 1-2"))
    parts.append(
        "</div><p>The paper's Table 2 acceleration SEs and the negative-acceleration B and contribution are "
        "typesetting errors, and its hybrid acceleration B is not on the same CMF scale "
        "(docs/models.md, <i>The paper's tables, read closely</i>).</p>"
    )

    if len(fits):
        diag = fits[fits["vehicle_id"].isna()][
            ["model", "year", "n", "n_trips", "n_excluded", "adj_r2", "sigma2", "within_trip_rho", "vif_json"]
        ]
        parts.append(_frame_html(diag, "Fit diagnostics (fleet): n, exclusions, residual variance, VIFs"))
    parts.append(_frame_html(outputs.accuracy, "Accuracy: in-sample, year-ahead and k-fold"))
    checks = physics_checks(c, mass_kg=mass_kg) if len(c) else pd.DataFrame()
    if len(checks):
        failed = checks[~checks["passed"]]
        parts.append(
            _frame_html(
                failed[["model", "year", "vehicle_id", "check", "value", "detail"]],
                "Physics warnings (checks that failed)",
            )
        )
    s = outputs.screening
    if len(s):
        summary = (
            s[s["vehicle_id"].isna()]
            .groupby(["model", "decision"], dropna=False)
            .size()
            .unstack(fill_value=0)
            .reset_index()
        )
        parts.append(
            _frame_html(summary, "Screening: candidates and decisions (fleet fits, all iterations)", "{:.0f}")
        )

    parts.append("<h2>Figures</h2>")
    pngs = report_pngs(outputs, trips, segments, telemetry) if pngs is None else pngs
    for name, png in pngs.items():
        parts.append(f"<h3>{html.escape(name.replace('_', ' '))}</h3>" + _img(png, name))
    if telemetry is not None and len(telemetry):
        parts.append(
            _frame_html(F.quadrant_table(telemetry).reset_index(), "Four quadrants: seconds and energy")
        )
    parts.append("</body></html>")
    return "".join(parts)
