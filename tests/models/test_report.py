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
    assert "cmf" in md and md["cmf"].startswith("![cmf](data:image/png;base64,")


def test_quadrants_count_every_second_once():
    tele = pd.DataFrame(
        {"accel_mps2": [1.0, -1.0, -1.0, 0.5, np.nan], "battery_power_kw": [20, 5, -30, -10, 3]}
    )
    q = quadrant_table(tele)
    assert q["seconds"].tolist() == [1, 1, 1, 1]
    assert q.loc["III", "energy_kwh"] == -30 / 3600
