"""The Dagster UI in a real browser: after `ev-energy run`, the UI on the same instance shows what the
command line built and the landing sensor requests nothing; the asset graph lists every asset and
check, and a materialization launched from the UI succeeds.

Headless Debian chromium driven by Playwright; `scripts/test.sh` installs chromium when it can.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

CHROMIUM = Path(os.environ.get("EV_ENERGY_CHROMIUM", "/usr/bin/chromium"))
REPO = Path(__file__).resolve().parents[1]
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(), reason=f"no chromium at {CHROMIUM} (scripts/test.sh installs it)"
    ),
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _graphql(url: str, query: str, variables: dict | None = None) -> dict:
    body = json.dumps({"query": query, "variables": variables or {}}).encode()
    request = urllib.request.Request(f"{url}/graphql", body, {"Content-Type": "application/json"})
    with urllib.request.urlopen(request, timeout=10) as response:
        return json.loads(response.read())


def _wait_loaded(url: str, process: subprocess.Popen, timeout: float = 180) -> None:
    query = "{ workspaceOrError { ... on Workspace { locationEntries { name loadStatus } } } }"
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"dagster dev exited with {process.returncode}")
        try:
            entries = _graphql(url, query)["data"]["workspaceOrError"]["locationEntries"]
            if entries and all(e["loadStatus"] == "LOADED" for e in entries):
                return
        except (OSError, KeyError, TypeError, ValueError):
            pass
        time.sleep(1)
    raise TimeoutError("the code location did not load")


@contextmanager
def _dagster_dev(env: dict[str, str], log_path: Path) -> Iterator[str]:
    """`dagster dev` on this repository's workspace with ``env``; yields its URL once the code has loaded."""
    port = _free_port()
    dagster = Path(sys.executable).with_name("dagster")
    log = open(log_path, "w")  # noqa: SIM115 - closed in the teardown below
    process = subprocess.Popen(
        [str(dagster), "dev", "-w", str(REPO / "workspace.yaml"), "-h", "127.0.0.1", "-p", str(port)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        _wait_loaded(url, process)
        yield url
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
        log.close()


def _browser() -> Iterator:
    from playwright.sync_api import expect, sync_playwright

    # A loaded 2-core machine takes longer than Playwright's 5 s assertion default for the UI to
    # load the code location: until then an asset page shows the asset as external, without metadata.
    expect.set_options(timeout=60_000)

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1600, "height": 1000})
        page = context.new_page()
        page.set_default_timeout(30_000)
        yield page
        browser.close()


SENSOR_TICKS = """
query ($selector: SensorSelector!) {
  sensorOrError(sensorSelector: $selector) {
    ... on Sensor { sensorState { ticks(limit: 5) { status runIds skipReason error { message } } } }
  }
}"""
LATEST_MATERIALIZATION = """
query ($key: AssetKeyInput!) {
  assetOrError(assetKey: $key) {
    ... on Asset { assetMaterializations(limit: 1) { runId metadataEntries { label } } }
  }
}"""
LATEST_OBSERVATION = """
query ($key: AssetKeyInput!) {
  assetOrError(assetKey: $key) {
    ... on Asset { assetObservations(limit: 1) { runId metadataEntries { label } } }
  }
}"""


def test_ui_shows_what_the_command_line_ran_and_the_sensor_requests_nothing(
    sim_week: tuple[Path, Path], tmp_path: Path
) -> None:
    """`ev-energy run` over two days, then `dagster dev` on the same DAGSTER_HOME (function-scoped: it
    is stopped before the module's own server starts)."""
    from playwright.sync_api import expect

    source, _ = sim_week
    landing = tmp_path / "landing"
    (landing / "leaf01").mkdir(parents=True)
    days = sorted(p.name.split("_")[1][:10] for p in (source / "leaf01").glob("*.log.gz") if p.stat().st_size)
    for path in (source / "leaf01").iterdir():
        if path.name == "vehicle.toml" or any(d in path.name for d in days[:2]):
            shutil.copy2(path, landing / "leaf01" / path.name)
    home, dagster_home = tmp_path / "home", tmp_path / "dagster_home"
    env = {
        **os.environ,
        "DAGSTER_HOME": str(dagster_home),
        "EV_ENERGY_LANDING": str(landing),
        "EV_ENERGY_HOME": str(home),
        "EV_ENERGY_START_DATE": "2013-01-01",
        "GX_ANALYTICS_ENABLED": "false",
    }
    ev_energy = Path(sys.executable).with_name("ev-energy")
    done = subprocess.run(
        [str(ev_energy), "run", "--landing", str(landing), "--home", str(home)],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert (dagster_home / "dagster.yaml").exists(), "the run seeds the instance the UI opens"

    with _dagster_dev(env, tmp_path / "dagster.log") as url:
        coefficients = _graphql(url, LATEST_MATERIALIZATION, {"key": {"path": ["coefficients"]}})
        [latest] = coefficients["data"]["assetOrError"]["assetMaterializations"]
        assert "tables" in {e["label"] for e in latest["metadataEntries"]}
        report = _graphql(url, LATEST_MATERIALIZATION, {"key": {"path": ["report"]}})
        [figures] = report["data"]["assetOrError"]["assetMaterializations"]
        labels = [e["label"] for e in figures["metadataEntries"]]
        assert len(labels) > 3, "the report's figures are its metadata"
        figure = next(label for label in labels if label != "path")
        observed = _graphql(url, LATEST_OBSERVATION, {"key": {"path": ["report"]}})
        [summary] = observed["data"]["assetOrError"]["assetObservations"]
        assert {"run_summary", "days_quarantined", "log"} <= {e["label"] for e in summary["metadataEntries"]}

        for page in _browser():
            page.goto(f"{url}/assets/coefficients")
            expect(page.get_by_text("tables", exact=True).first).to_be_visible()
            page.goto(f"{url}/assets/report")
            expect(page.get_by_text(figure, exact=True).first).to_be_visible()
            # The run's summary: an observation of the report, on its events.
            page.goto(f"{url}/assets/report?view=events")
            expect(page.get_by_text("run_summary", exact=True).first).to_be_visible()

        selector = {
            "repositoryLocationName": "ev_energy",
            "repositoryName": "__repository__",
            "sensorName": "landing_files",
        }
        deadline = time.monotonic() + 180
        ticks: list = []
        while time.monotonic() < deadline:
            state = _graphql(url, SENSOR_TICKS, {"selector": selector})["data"]["sensorOrError"]
            ticks = [t for t in state["sensorState"]["ticks"] if t["status"] != "STARTED"]
            if ticks:
                break
            time.sleep(3)
        assert ticks, "the daemon evaluated the landing sensor"
        assert ticks[0]["status"] in ("SKIPPED", "SUCCESS") and ticks[0]["runIds"] == [], ticks[0]
        runs = _graphql(url, "{ runsOrError { ... on Runs { results { jobName } } } }")
        assert sorted(r["jobName"] for r in runs["data"]["runsOrError"]["results"]) == [
            "models",
            "vehicle_days",
        ]


@pytest.fixture(scope="module")
def dagster_ui(sim_week: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    landing, _ = sim_week
    root = tmp_path_factory.mktemp("ui")
    dagster_home = root / "dagster_home"
    dagster_home.mkdir()
    shutil.copy(REPO / "deploy" / "dagster.yaml", dagster_home / "dagster.yaml")
    env = {
        **os.environ,
        "DAGSTER_HOME": str(dagster_home),
        "EV_ENERGY_LANDING": str(landing),
        "EV_ENERGY_HOME": str(root / "home"),
        "EV_ENERGY_START_DATE": "2013-01-01",
        "GX_ANALYTICS_ENABLED": "false",
    }
    with _dagster_dev(env, root / "dagster.log") as url:
        yield url


@pytest.fixture(scope="module")
def page(dagster_ui: str) -> Iterator:
    yield from _browser()


def test_catalog_lists_every_asset_and_check(dagster_ui: str, page) -> None:
    from playwright.sync_api import expect

    from assets.definitions import defs

    graph = defs.resolve_asset_graph()
    page.goto(f"{dagster_ui}/assets")
    for key in graph.get_all_asset_keys():
        name = re.escape(key.to_user_string())
        # A catalog row's link is named by its icon's label and the key: "trips trips".
        row = page.get_by_role("link", name=re.compile(rf"^({name} )?{name}$"))
        expect(row.first).to_be_visible()
    for check in graph.asset_check_keys:
        asset = check.asset_key.to_user_string()
        page.goto(f"{dagster_ui}/assets/{asset}?view=checks")
        expect(page.get_by_text(check.name, exact=True).first).to_be_visible()


def test_materialization_launched_from_the_ui_succeeds(dagster_ui: str, page) -> None:
    from playwright.sync_api import expect

    page.goto(f"{dagster_ui}/assets/screening")
    button = page.get_by_role("button", name=re.compile(r"Materialize( all)?$"))
    expect(button.first).to_be_visible()
    button.first.click()
    query = "{ runsOrError { ... on Runs { results { runId status } } } }"
    deadline = time.monotonic() + 240
    status = None
    while time.monotonic() < deadline:
        runs = _graphql(dagster_ui, query)["data"]["runsOrError"]["results"]
        if runs:
            status = runs[0]["status"]
            if status in ("SUCCESS", "FAILURE", "CANCELED"):
                break
        time.sleep(2)
    assert status == "SUCCESS", f"the run launched from the UI ended {status}"
