"""The HTML report is self-contained and shows the tables and figures."""

from __future__ import annotations

import base64

import numpy as np
import pandas as pd

from pipelines.models import fit_all
from pipelines.report import build_report, figures, figures_markdown, report_pngs
from pipelines.report.figures import quadrant_table
from pipelines.report.html import PREDICTION_FIGURES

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


def _lake_of_days(con, days: int, rows_per_day: int = 3_000) -> None:
    """``telemetry`` and ``vehicle_days`` tables as the warehouse has them, for two vehicles."""
    con.execute(
        """
        CREATE OR REPLACE TABLE telemetry AS
        SELECT 'v' || (i % 2) AS vehicle_id,
               TIMESTAMPTZ '2014-01-01 00:00:00+00' + to_seconds(i // 2) AS ts,
               sin(i) AS accel_mps2, cos(i) * 20 AS battery_power_kw, 40.0 AS speed_kmh,
               CAST(TIMESTAMP '2014-01-01' + to_seconds(i // 2) AS DATE) AS date
        FROM range($n) AS r(i)
        """,
        {"n": days * rows_per_day},
    )
    con.execute(
        """
        CREATE OR REPLACE TABLE vehicle_days AS
        SELECT vehicle_id, date, 'ok' AS status, count(*) AS rows FROM telemetry GROUP BY ALL
        """
    )


def test_telemetry_sample_is_about_its_size_the_same_rows_on_a_rerun_and_kept_as_days_are_added():
    import duckdb

    from pipelines.report.stage import telemetry_sample

    con = duckdb.connect()
    _lake_of_days(con, days=1)  # 3 000 rows, fewer than the sample: all of them
    assert len(telemetry_sample(con, 5_000)) == 3_000
    _lake_of_days(con, days=40)  # 120 000 rows
    first = telemetry_sample(con, 10_000)
    assert 9_000 < len(first) < 11_000  # a share of each day's rows, not a fixed count
    pd.testing.assert_frame_equal(first, telemetry_sample(con, 10_000))  # repeatable, in one order
    keys = con.execute("SELECT vehicle_id, ts, accel_mps2 FROM telemetry").df()
    picked = keys.merge(first[["accel_mps2"]], on="accel_mps2")
    # Twice the days, the same share: every row kept before is kept again (the hash decides, not a draw).
    _lake_of_days(con, days=80)
    again = telemetry_sample(con, 20_000)
    assert 18_000 < len(again) < 22_000
    assert set(picked["accel_mps2"]) <= set(again["accel_mps2"])
    con.execute("DROP TABLE telemetry")
    assert telemetry_sample(con, 10_000) is None  # no telemetry: no figure


def test_figures_drawn_in_a_worker_are_the_same_pngs(monkeypatch):
    s = make_synthetic(200, seed=5)
    out = fit_all(s.trips, s.segments, None, run_id="rep", code_version="t", kfolds=3, vehicles=False)
    alone = report_pngs(out, s.trips, s.segments)
    drawn_here: list[int] = []
    render = figures.to_png_base64
    monkeypatch.setattr(figures, "to_png_base64", lambda fig: drawn_here.append(1) or render(fig))
    shared = report_pngs(out, s.trips, s.segments, workers=2)
    assert list(shared) == list(alone) and shared == alone  # the same figures, order and bytes
    away = [name for name in alone if name in PREDICTION_FIGURES]
    assert "interval_width" in away
    assert len(drawn_here) == len(alone) - len(away)  # those were drawn in the worker
