"""The report's top in headless Chromium, after a small simulated run: what an analyst sees first.

The screenshot goes to the test's tmp folder; with ``UPDATE_SCREENSHOTS=1`` also to docs/report-top.png,
the figure the README shows.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from test_ui import CHROMIUM, CHROMIUM_ARGS, REPO

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"no chromium at {CHROMIUM} (scripts/test.sh installs it)"
    ),
]


@pytest.fixture(scope="module")
def report_html(sim_week: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    import dagster

    from assets.runner import run_pipeline

    landing, _ = sim_week
    home = tmp_path_factory.mktemp("report_run") / "home"
    with dagster.DagsterInstance.ephemeral() as instance:  # held: a temporary one can be collected mid-run
        assert run_pipeline(landing, home, instance=instance).success
    return home / "published" / "report.html"


def test_report_top_screenshot(report_html: Path, tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    shot = tmp_path / "report-top.png"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.goto(report_html.as_uri())
        summary = page.locator("section.summary").inner_text()
        page.screenshot(path=str(shot))
        text = page.locator("body").inner_text()
        browser.close()
    for label in ("Data", "Vehicles", "Trips", "Quarantined days", "Best model"):
        assert label in summary
    assert "<NA>" not in text and "vif_json" not in text and "rel error" not in text
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and shot.stat().st_size > 20_000
    if os.environ.get("UPDATE_SCREENSHOTS") == "1":
        shutil.copyfile(shot, REPO / "docs" / "report-top.png")
