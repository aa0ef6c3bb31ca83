"""The model report: one self-contained HTML file (figures inlined as base64 PNG) and Dagster metadata.

``build_report`` returns the HTML text; ``figures_markdown`` returns Markdown snippets with inlined PNGs
and the same captions for ``MetadataValue.md`` in the Dagster UI. Both take the published tables only,
so the report can be rebuilt from the warehouse without refitting.
"""

from __future__ import annotations

import html
import json
from collections.abc import Callable, Mapping
from functools import partial

import numpy as np
import pandas as pd

from pipelines.models.physics import physics_checks
from pipelines.models.tables import COLUMNS, MODEL_LABELS, paper_reference_rows, paper_rows
from pipelines.models.terms import with_year
from pipelines.models.validation import SUBSETS
from pipelines.report import figures as F
from pipelines.vehicles import PAPER_MASS_KG
from pipelines.workers import worker_pool

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
td,th{border-bottom:1px solid #ddd;padding:3px 8px;text-align:right}
td:first-child,th:first-child{text-align:left}
th{background:#f4f4f4}
tr.model td{font-weight:bold;background:#f4f4f4}
.pair{display:flex;gap:1.5em;align-items:flex-start}
.pair table{font-size:0.8em}
.pair td,.pair th{padding:2px 5px}
td:not(:first-child){white-space:nowrap}
details{margin:1em 0}
.summary{background:#f6f8fa;border:1px solid #ddd;border-radius:6px;padding:0.6em 1.2em}
.summary th{background:none;text-align:left;font-weight:normal;color:#555;border:none}
.summary td{text-align:left;border:none}
.warn{color:#a40}
img{max-width:100%}
figure{margin:1em 0 2em 0}
figcaption{color:#444;font-size:0.9em;max-width:800px}
caption{caption-side:top;text-align:left;font-weight:bold;padding:4px 0}
"""

METHOD_LABELS = {
    "in_sample": "in-sample",
    "year_ahead": "year-ahead",
    "year_back": "year-back",
    "kfold": "k-fold (weeks)",
    "loto": "leave-one-trip-out",
}
# The out-of-sample methods in the order the summary prefers them for "the best model".
OUT_OF_SAMPLE = ("year_ahead", "year_back", "kfold", "loto")

# Column → header with its unit, and how its numbers are written.
_HEADERS = {
    "model": "model",
    "year": "year",
    "vehicle_id": "vehicle",
    "status": "status",
    "why": "why",
    "method": "method",
    "n": "rows",
    "n_trips": "trips",
    "n_excluded": "trips excluded",
    "adj_r2": "adjusted R²",
    "sigma2": "residual variance (kWh²)",
    "within_trip_rho": "within-trip ρ",
    "mape_pct": "MAPE (%)",
    "wape_pct": "WAPE (%)",
    "subset": "trips",
    "n_test": "test trips",
    "median_ape_pct": "median APE (%)",
    "bias_pct": "bias (%)",
    "mae_kwh": "MAE (kWh)",
    "rmse_kwh": "RMSE (kWh)",
    "coverage_90": "inside 90 % interval (%)",
    "coverage_95": "inside 95 % interval (%)",
    "coverage_99": "inside 99 % interval (%)",
    "check": "check",
    "value": "value",
    "detail": "detail",
    "seconds": "seconds",
    "energy_kwh": "energy (kWh)",
    "meaning": "meaning",
    "quadrant": "quadrant",
    "trip_energy": "measured trip energy",
}
_FORMATS = {
    "adj_r2": "{:.3f}",
    "sigma2": "{:.3g}",
    "within_trip_rho": "{:.2f}",
    "mape_pct": "{:.1f}",
    "wape_pct": "{:.1f}",
    "median_ape_pct": "{:.1f}",
    "bias_pct": "{:+.1f}",
    "mae_kwh": "{:.2f}",
    "rmse_kwh": "{:.2f}",
    "energy_kwh": "{:.1f}",
    "value": "{:.3g}",
}
_PERCENT_OF_ONE = ("coverage_90", "coverage_95", "coverage_99")

# Figure name → (title, caption in words).
CAPTIONS = {
    "interval_width": (
        "How wide the intervals are: confidence and prediction",
        "Left: half-width of the 99 % confidence interval of the mean prediction, as a share of the "
        "prediction (the paper's Fig. 5, whose trips above 5 kWh stay within the dashed 5 %: the "
        "coefficients are well known). Right: half-width of the 99 % prediction interval of one trip, "
        "where its measured energy falls (fleet, all-years fits). The prediction interval follows each "
        "fit's variance model of the trip error (distance, duration, climate use), so it is wider for "
        "long trips and narrower for short ones than a constant variance would make it.",
    ),
    "error_histograms_in_sample": (
        "Relative errors, in-sample",
        "Distribution of (measured − predicted) / measured per trip for each model, on the trips it was "
        "fitted on (the paper's Figs. 7 and 10).",
    ),
    "error_histograms_year_ahead": (
        "Relative errors, year-ahead",
        "The same distribution when each year's fit predicts the next year's trips: the honest test of a "
        "model used for planning.",
    ),
    "term_shares_macro": (
        "What the auxiliaries and the constant weigh (macro model)",
        "Share of the predicted energy per trip taken by the auxiliary (time × climate) term and by the "
        "constant term of the macro model (the paper's Figs. 3-4).",
    ),
    "regen_share": (
        "Energy recovered by regenerative braking",
        "Regenerated energy as a share of the traction energy per trip (the paper's Fig. 12); the dashed "
        "line is the mean.",
    ),
    "four_quadrants": (
        "Four-quadrant operation",
        "Acceleration against battery power at 1 Hz (+ = discharge), a sample of the telemetry; quadrants "
        "I-IV are named in the table below (the paper's Fig. 13).",
    ),
    "cmf": (
        "Kinetic-energy intensity (CMF)",
        "Distribution of the CMF, the positive kinetic-energy change per metre, for whole trips and for "
        "2-minute segments (the paper's Figs. 14-15).",
    ),
}


def figure_caption(name: str) -> tuple[str, str]:
    """The title and the caption in words of a report figure (``rel_error_<model>`` for every model)."""
    if name in CAPTIONS:
        return CAPTIONS[name]
    if name.startswith("rel_error_"):
        model = name.removeprefix("rel_error_")
        label = MODEL_LABELS.get(model, model)
        return (
            f"Relative error against trip energy, {label}",
            f"(measured − predicted) / measured for each trip against its measured energy, {label}, "
            "in-sample on the all-years fleet fit (the paper's Figs. 6, 8 and 11); dashed lines at ±25 %. "
            "Short trips carry the largest relative errors.",
        )
    return name.replace("_", " "), ""


def _paper_html(rows: list[list[str]], caption: str) -> str:
    out = [f"<table><caption>{html.escape(caption)}</caption><tr>"]
    out += [f"<th>{html.escape(c)}</th>" for c in COLUMNS] + ["</tr>"]
    for r in rows:
        cls = ' class="model"' if (r[1] or r[2]) else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>")
    return "".join(out) + "</table>"


def _img(png_base64: str, name: str) -> str:
    title, caption = figure_caption(name)
    return (
        f'<figure><img alt="{html.escape(title)}" src="data:image/png;base64,{png_base64}"/>'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def _cell(column: str, v: object) -> str:
    if v is None or (not isinstance(v, str) and pd.isna(v)):
        return {"year": "all years", "vehicle_id": "fleet"}.get(column, "")
    if column == "model":
        return MODEL_LABELS.get(str(v), str(v))
    if column == "method":
        return METHOD_LABELS.get(str(v), str(v))
    if column in _PERCENT_OF_ONE:
        return f"{float(v) * 100:.1f}"
    if column in _FORMATS and isinstance(v, (int, float, np.number)):
        return _FORMATS[column].format(float(v))
    if isinstance(v, (float, np.floating)) and column.endswith("(%)"):
        return f"{float(v):.1f}"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.0f}" if float(v).is_integer() else f"{float(v):.3g}"
    return str(v)


def table_html(frame: pd.DataFrame | None, caption: str, headers: Mapping[str, str] | None = None) -> str:
    """A typeset table: units in the headers, "all years" and "fleet" for the empty keys, rounded numbers."""
    if frame is None or frame.empty:
        return f"<p>{html.escape(caption)}: nothing to show.</p>"
    names = {**_HEADERS, **(headers or {})}
    out = [f"<table><caption>{html.escape(caption)}</caption><tr>"]
    out += [f"<th>{html.escape(names.get(str(c), str(c)))}</th>" for c in frame.columns] + ["</tr>"]
    for row in frame.itertuples(index=False):
        cells = (html.escape(_cell(str(c), v)) for c, v in zip(frame.columns, row, strict=True))
        out.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return "".join(out) + "</table>"


def vif_table(fits: pd.DataFrame) -> pd.DataFrame:
    """Variance inflation factors of the fleet fits: one row per model and year, one column per term."""
    rows = []
    for fit in fits.itertuples(index=False):
        vifs = json.loads(fit.vif_json) if isinstance(fit.vif_json, str) and fit.vif_json else {}
        rows.append(
            {"model": fit.model, "year": fit.year, **{t: round(float(v), 1) for t, v in vifs.items()}}
        )
    return pd.DataFrame(rows)


# The by-subset tables: accuracy column → what its header says after the model's name.
SUBSET_SCORES = {"mape_pct": "MAPE (%)", "wape_pct": "WAPE (%)", "coverage_99": "inside 99 % (%)"}


def accuracy_by_subset_wide(acc: pd.DataFrame, score: str) -> pd.DataFrame:
    """One score of the ``accuracy`` table by subset, as the report shows it.

    One row per method and subset (energy bins and temperature bands; ``all`` is the main table's), one
    column per model, and the method's test trips in the subset (the same for every model).
    """
    if acc is None or acc.empty or "subset" not in acc:
        return pd.DataFrame()
    a = acc[acc["subset"] != "all"]
    keys = ["method", "subset"]
    wide = a.pivot_table(index=keys, columns="model", values=score, dropna=False)
    wide = wide[[m for m in MODEL_LABELS if m in wide.columns]]
    percent = 100.0 if score.startswith("coverage") else 1.0
    wide = (wide * percent).round(1)
    wide.columns = [f"{MODEL_LABELS[m]}: {SUBSET_SCORES[score]}" for m in wide.columns]
    n_test = a.groupby(keys)["n_test"].max()
    out = pd.concat([n_test, wide], axis=1).reset_index()
    out = out.assign(
        _m=out["method"].map({m: i for i, m in enumerate(METHOD_LABELS)}),
        _s=out["subset"].map({s: i for i, s in enumerate(SUBSETS)}),
    )
    return out.sort_values(["_m", "_s"]).drop(columns=["_m", "_s"]).reset_index(drop=True)


def best_model(acc: pd.DataFrame) -> str:
    """The most accurate model in words: lowest MAPE, out of sample when the run has out-of-sample rows."""
    if acc is None or acc.empty:
        return "no accuracy scored (no fits)"
    if "subset" in acc:
        acc = acc[acc["subset"] == "all"]
    for method in (*OUT_OF_SAMPLE, "in_sample"):
        a = acc[(acc["method"] == method) & acc["mape_pct"].notna()]
        if len(a):
            r = a.sort_values("mape_pct").iloc[0]
            wape = f", WAPE {r['wape_pct']:.1f} %" if "wape_pct" in r and pd.notna(r["wape_pct"]) else ""
            return (
                f"{MODEL_LABELS.get(r['model'], r['model'])}: {r['mape_pct']:.1f} % mean absolute error"
                f"{wape}, bias {r['bias_pct']:+.1f} %, {METHOD_LABELS[method]} over {int(r['n'])} trips"
            )
    return "no accuracy scored"


def _summary(trips: pd.DataFrame, acc: pd.DataFrame, quarantined: pd.DataFrame | None, prov) -> str:
    days = pd.to_datetime(trips["date"]).dt.date
    first, last = days.min(), days.max()
    vehicles = sorted(str(v) for v in trips["vehicle_id"].dropna().unique())
    named = f" ({', '.join(vehicles)})" if 0 < len(vehicles) <= 5 else ""
    if quarantined is None or quarantined.empty:
        quarantine = "none"
    else:
        reasons = quarantined["reason"].value_counts()
        quarantine = f"{len(quarantined)} vehicle-day(s): " + "; ".join(
            f"{reason} ({n})" for reason, n in reasons.head(3).items()
        )
        if len(reasons) > 3:
            quarantine += f"; {len(reasons) - 3} other reason(s)"
    rows = [
        (
            "Data",
            f"{first} to {last} ({days.nunique()} days with trips)" if len(trips) else "no trips",
        ),
        ("Vehicles", f"{len(vehicles)}{named}"),
        (
            "Trips",
            f"{len(trips)}, {trips['distance_km'].sum():,.0f} km, {trips['energy_kwh'].sum():,.0f} kWh"
            if len(trips)
            else "0",
        ),
        ("Quarantined days", quarantine),
        ("Best model", best_model(acc)),
        ("Run", f"{prov.get('run_id', '')}, ev-energy {prov.get('code_version', '')}"),
    ]
    body = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<section class='summary'><table>{body}</table></section>"


# Drawn in a worker while this process draws the others, when there are workers: the figures of the
# predictions alone (the least data to send), about half of the report's drawing time.
PREDICTION_FIGURES = ("interval_width", "error_histograms_in_sample", "error_histograms_year_ahead")


def _figure_draws(outputs, trips: pd.DataFrame, segments, telemetry) -> dict[str, Callable[[], object]]:
    """Every report figure by name, in the report's order, as a call that draws it."""
    p = outputs.predictions
    draws: dict[str, Callable[[], object]] = {}
    if len(p):
        draws["interval_width"] = partial(F.interval_width, p)
        for model in ("macro", "hybrid", "micro_2min"):
            draws[f"rel_error_{model}"] = partial(F.relative_error_vs_energy, p, model)
        draws["error_histograms_in_sample"] = partial(F.error_histograms, p)
        if (p["method"] == "year_ahead").any():
            draws["error_histograms_year_ahead"] = partial(F.error_histograms, p, method="year_ahead")
    draws["term_shares_macro"] = partial(F.term_shares, outputs.fits, trips, "macro")
    if "regen_share" in trips:
        draws["regen_share"] = partial(F.regen_share, trips)
    if telemetry is not None and len(telemetry):
        draws["four_quadrants"] = partial(F.four_quadrants, telemetry)
    if "cmf" in trips:
        draws["cmf"] = partial(F.cmf_histograms, trips, segments)
    return draws


def report_figures(
    outputs, trips: pd.DataFrame, segments: pd.DataFrame | None, telemetry: pd.DataFrame | None = None
) -> dict[str, object]:
    """All report figures by name (matplotlib Figures; the caller converts or closes them)."""
    return {name: draw() for name, draw in _figure_draws(outputs, trips, segments, telemetry).items()}


def draw_pngs(draws: list[Callable[[], object]]) -> list[str]:
    """Each figure drawn and rendered as base64 PNG (a worker's task of :func:`report_pngs`)."""
    return [F.to_png_base64(draw()) for draw in draws]


def report_pngs(outputs, trips, segments=None, telemetry=None, *, workers: int = 1) -> dict[str, str]:
    """Every report figure rendered once, as base64 PNG: the HTML report and the UI share them.

    ``workers`` > 1: the :data:`PREDICTION_FIGURES` are drawn in a worker meanwhile; the same PNGs.
    """
    draws = _figure_draws(outputs, trips, segments, telemetry)
    away = [name for name in draws if name in PREDICTION_FIGURES]
    with worker_pool(workers, len(away), min_tasks=1) as pool:
        there = pool.submit(draw_pngs, [draws[name] for name in away]) if pool is not None else None
        here = [name for name in draws if there is None or name not in away]
        pngs = dict(zip(here, draw_pngs([draws[name] for name in here]), strict=True))
        if there is not None:
            pngs.update(zip(away, there.result(), strict=True))
    return {name: pngs[name] for name in draws}


def figures_markdown(
    outputs, trips, segments=None, telemetry=None, *, pngs: dict[str, str] | None = None
) -> dict[str, str]:
    """Figure name → Markdown with its title, the PNG inlined and its caption (Dagster ``MetadataValue.md``)."""
    pngs = report_pngs(outputs, trips, segments, telemetry) if pngs is None else pngs
    out = {}
    for name, png in pngs.items():
        title, caption = figure_caption(name)
        out[name] = f"**{title}**\n\n![{title}](data:image/png;base64,{png})\n\n{caption}"
    return out


def build_report(
    outputs,
    trips: pd.DataFrame,
    segments: pd.DataFrame | None = None,
    *,
    telemetry: pd.DataFrame | None = None,
    mass_kg: float | Mapping[str, float] = PAPER_MASS_KG,
    title: str = "EV energy consumption models",
    pngs: dict[str, str] | None = None,
    quarantined: pd.DataFrame | None = None,
) -> str:
    """The report as one self-contained HTML document.

    Args:
        outputs: :class:`pipelines.models.ModelOutputs` (or anything with the same table attributes).
        trips, segments: the tables the fits used (for per-trip shares, regen share and CMF).
        telemetry: optional 1 Hz rows with ``accel_mps2`` and ``battery_power_kw`` (four quadrants).
        mass_kg: vehicle mass for the climb-efficiency check.
        pngs: the figures from :func:`report_pngs`, when the caller also needs them elsewhere.
        quarantined: the lake's quarantine (``pipelines.quality.quarantine.load``) for the summary.
    """
    trips = with_year(trips)
    c, fits = outputs.coefficients, outputs.fits
    prov = fits.iloc[0] if len(fits) else {}
    years = sorted(int(y) for y in c["year"].dropna().unique()) if len(c) else []
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"]
    parts += [f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    parts.append(
        "<p>Multiple linear regression of battery energy per trip after De Cauwer, Van Mierlo and "
        "Coosemans, <i>Energies</i> 2015: the macro model (trip totals), the hybrid model (trip totals and "
        "a kinetic-energy intensity) and the micro model (2-minute segments).</p>"
    )
    parts.append(_summary(trips, outputs.accuracy, quarantined, prov))
    bad = fits[fits["status"] != "ok"] if len(fits) else fits
    if len(bad):
        kinds = ", ".join(f"{n} {status}" for status, n in bad["status"].value_counts().items())
        parts.append(
            f"<details><summary>{len(bad)} of {len(fits)} fits are not published as sound ({kinds})"
            "</summary>"
            + table_html(bad[["model", "year", "vehicle_id", "status", "why"]], "Fits not published as sound")
            + "</details>"
        )

    parts.append("<h2>Ours beside the paper's Tables 1 and 2 (all years, fleet)</h2>")
    for model in ("macro", "hybrid", "micro_2min"):
        parts.append("<div class='pair'>")
        parts.append(_paper_html(paper_rows(c, year=None, models=(model,)), "This data"))
        parts.append(_paper_html(paper_reference_rows((model,)), "De Cauwer et al. 2015"))
        parts.append("</div>")
    parts.append(
        "<p>B in kWh per unit of its regressor; SE B its standard error; β the standardised coefficient; "
        "P the p-value; contribution the term's average share of the predicted energy. The paper's Table 2 "
        "acceleration SEs and the negative-acceleration B and contribution are typesetting errors, and its "
        "hybrid acceleration B is not on the same CMF scale (docs/models.md, <i>The paper's tables, read "
        "closely</i>).</p>"
    )
    parts.append("<h2>Coefficients per year and for all years, every model, fleet</h2>")
    for year in [*years, None]:
        parts.append(_paper_html(paper_rows(c, year=year), "All years" if year is None else str(year)))

    parts.append("<h2>Accuracy</h2>")
    acc = outputs.accuracy
    if len(acc):
        overall = acc[acc["subset"] == "all"] if "subset" in acc else acc
        cols = ["model", "method", "n_test", "n", "mape_pct", "wape_pct", "median_ape_pct", "bias_pct"]
        cols += ["mae_kwh", "rmse_kwh", "coverage_90", "coverage_95", "coverage_99"]
        parts.append(
            table_html(
                overall[[c for c in cols if c in overall]],
                "Accuracy: in-sample, year-ahead, year-back and cross-validated (fleet fits)",
                {"n": "trips scored"},
            )
        )
        parts.append(
            "<p>Out of sample, every model predicts the same trips: the test period's trips minus only "
            "those excluded without a residual (a logger lapse of a minute or more, an analyst's "
            "decision), and each training set is screened on its own. In-sample rows score each "
            "model's own screened trips. MAPE leaves out trips under 0.05 kWh; WAPE = Σ|error| / "
            "Σ|measured| weighs trips by their energy.</p>"
        )
    for score in SUBSET_SCORES:
        caption = {
            "mape_pct": "Accuracy by trip size and temperature: mean absolute percentage error",
            "wape_pct": "Accuracy by trip size and temperature: weighted absolute percentage error",
            "coverage_99": "Coverage by trip size and temperature: share of trips inside the 99 % interval",
        }[score]
        parts.append(table_html(accuracy_by_subset_wide(acc, score), f"{caption} (fleet fits)"))
    if len(fits):
        fleet = fits[fits["vehicle_id"].isna()]
        diag = fleet[["model", "year", "n", "n_trips", "n_excluded", "adj_r2", "sigma2", "within_trip_rho"]]
        parts.append("<h2>Fit diagnostics (fleet)</h2>")
        parts.append(table_html(diag, "Rows, exclusions, fit and residual variance"))
        parts.append(
            table_html(vif_table(fleet), "Variance inflation factors per term (above 10: collinear)")
        )
    checks = physics_checks(c, mass_kg=mass_kg) if len(c) else pd.DataFrame()
    if len(checks):
        failed = checks[~checks["passed"]]
        parts.append(
            table_html(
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
        parts.append(table_html(summary, "Screening: trips per decision (fleet fits, all iterations)"))

    parts.append("<h2>Figures</h2>")
    pngs = report_pngs(outputs, trips, segments, telemetry) if pngs is None else pngs
    for name, png in pngs.items():
        parts.append(f"<h3>{html.escape(figure_caption(name)[0])}</h3>" + _img(png, name))
        if name == "four_quadrants" and telemetry is not None and len(telemetry):
            parts.append(
                table_html(F.quadrant_table(telemetry).reset_index(), "Four quadrants: time and energy")
            )
    parts.append("</body></html>")
    return "".join(parts)
