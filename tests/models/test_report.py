"""The HTML report is self-contained and shows the tables and figures."""

from __future__ import annotations

import base64

import numpy as np
import pandas as pd

from pipelines.models import fit_all
from pipelines.report import build_report, figures_markdown
from pipelines.report.figures import quadrant_table

from .synthetic import make_synthetic


def test_report_is_self_contained_html_with_tables_and_figures():
    s = make_synthetic(200, seed=5)
    out = fit_all(s.trips, s.segments, None, run_id="rep", code_version="t", kfolds=3, vehicles=False)
    rng = np.random.default_rng(0)
    tele = pd.DataFrame({"accel_mps2": rng.normal(0, 0.7, 5000), "battery_power_kw": rng.normal(5, 15, 5000)})
    doc = build_report(out, s.trips, s.segments, telemetry=tele)
    assert doc.startswith("<!doctype html>") and doc.endswith("</html>")
    assert "Model 2 hybrid" in doc and "(paper)" in doc and "rep" in doc
    assert "http://" not in doc and "https://" not in doc  # nothing fetched from outside
    imgs = doc.count("data:image/png;base64,")
    assert imgs >= 8
    first = doc.split("data:image/png;base64,")[1].split('"')[0]
    assert base64.b64decode(first)[:8] == b"\x89PNG\r\n\x1a\n"
    md = figures_markdown(out, s.trips, s.segments)
    assert md["cmf"].startswith(
        "**Kinetic-energy intensity (CMF)**\n\n![Kinetic-energy intensity (CMF)](data:image/png;base64,"
    )
    assert "2-minute segments" in md["cmf"]  # the caption in words, as in the HTML


def test_report_reads_as_a_document_not_a_dump():
    s = make_synthetic(200, seed=5)
    out = fit_all(s.trips, s.segments, None, run_id="rep", code_version="t", kfolds=3, vehicles=False)
    quarantined = pd.DataFrame(
        {
            "vehicle_id": ["v1", "v1", "v2"],
            "date": ["2013-01-02", "2013-01-03", "2013-01-02"],
            "reason": ["gap", "gap", "spike"],
        }
    )
    doc = build_report(out, s.trips, s.segments, quarantined=quarantined)
    summary = doc.split("<section class='summary'>")[1].split("</section>")[0]
    assert "Quarantined days</th><td>3 vehicle-day(s): gap (2); spike (1)" in summary
    assert f"<td>{len(s.trips)}, " in summary and "Best model</th><td>Model " in summary
    assert "year-ahead over" in summary  # two years: the best model is judged out of sample
    assert "<NA>" not in doc and "vif_json" not in doc and "{&quot;" not in doc  # no raw JSON
    assert "all years" in doc and "residual variance (kWh²)" in doc and "MAPE (%)" in doc
    assert "Variance inflation factors" in doc and "rel error" not in doc and "rel_error" not in doc
    assert "Relative error against trip energy, Model 1 macro" in doc and "<figcaption>" in doc
    by_size = doc.split("Accuracy by trip size and temperature: weighted")[1].split("</table>")[0]
    assert "Model 1 macro: WAPE (%)" in by_size and "year-ahead" in by_size and "year-back" in by_size
    assert "energy &lt; 1 kWh" in by_size or "energy 1-2.5 kWh" in by_size
    assert "Coverage by trip size" in doc and "WAPE (%)" in doc
    # numbers rounded: no float with more than 6 digits after the point (the raw JSON had 15)
    import re

    tables = "".join(re.findall(r"<table>.*?</table>", doc))
    assert not re.search(r"\d\.\d{7,}", tables)


def test_accuracy_by_subset_lays_out_the_accuracy_table_per_model():
    from pipelines.report.html import accuracy_by_subset_wide

    acc = pd.DataFrame(
        {
            "model": ["macro", "hybrid", "macro", "hybrid", "macro", "hybrid"],
            "method": "year_ahead",
            "subset": ["all", "all", "energy > 5 kWh", "energy > 5 kWh", "T < 5 °C", "T < 5 °C"],
            "n_test": [10, 10, 3, 3, 4, 4],
            "wape_pct": [8.0, 6.0, 4.0, 3.0, 7.0, 5.5],
            "coverage_99": [0.99, 0.98, 0.9, 1.0, 1.0, 0.75],
        }
    )
    t = accuracy_by_subset_wide(acc, "wape_pct")
    assert t["subset"].tolist() == ["energy > 5 kWh", "T < 5 °C"]  # "all" is the main table's
    assert t["n_test"].tolist() == [3, 4]
    assert t["Model 1 macro: WAPE (%)"].tolist() == [4.0, 7.0]
    assert t["Model 2 hybrid: WAPE (%)"].tolist() == [3.0, 5.5]
    c = accuracy_by_subset_wide(acc, "coverage_99")
    assert c["Model 2 hybrid: inside 99 % (%)"].tolist() == [100.0, 75.0]


def test_quadrants_count_every_second_once():
    tele = pd.DataFrame(
        {"accel_mps2": [1.0, -1.0, -1.0, 0.5, np.nan], "battery_power_kw": [20, 5, -30, -10, 3]}
    )
    q = quadrant_table(tele)
    assert q["seconds"].tolist() == [1, 1, 1, 1]
    assert q.loc["III", "energy_kwh"] == -30 / 3600
