"""The executor of scheduled and UI-launched runs: multiprocess, its steps forked from a server that
imported the code location and the steps' libraries once (the run launched from the UI in
tests/test_ui.py goes through it end to end)."""

from __future__ import annotations

import importlib.util
import multiprocessing

import dagster as dg
import pytest

from assets.execution import STEP_PRELOAD, executor_from_env


def test_multiprocess_steps_fork_from_a_server_that_preloaded_their_libraries(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv("EV_ENERGY_EXECUTOR", raising=False)
    monkeypatch.delenv("EV_ENERGY_STEP_START", raising=False)
    executor = executor_from_env()
    assert executor.name == "multiprocess"
    config = executor.apply_config_mapping({}).value["config"]
    assert config["start_method"] == {"forkserver": {"preload_modules": list(STEP_PRELOAD)}}
    # A module the server cannot import is skipped without a word (multiprocessing's forkserver
    # ignores the ImportError), and every step would import it again: each name must resolve.
    assert [m for m in STEP_PRELOAD if importlib.util.find_spec(m) is None] == []
    assert "assets.definitions" in STEP_PRELOAD  # the steps reconstruct the job from it


def test_without_forkserver_the_steps_start_as_dagster_starts_them(monkeypatch: pytest.MonkeyPatch) -> None:
    """Windows has no forkserver, and a deployment short of memory may choose spawn: Dagster's own
    default then (a fresh interpreter per step); a method it does not know is refused by name."""
    monkeypatch.delenv("EV_ENERGY_EXECUTOR", raising=False)
    monkeypatch.setenv("EV_ENERGY_STEP_START", "spawn")
    assert executor_from_env() is dg.multiprocess_executor
    monkeypatch.delenv("EV_ENERGY_STEP_START")
    monkeypatch.setattr(multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    assert executor_from_env() is dg.multiprocess_executor
    monkeypatch.setenv("EV_ENERGY_STEP_START", "fork")
    with pytest.raises(ValueError, match="EV_ENERGY_STEP_START must be one of forkserver, spawn; got 'fork'"):
        executor_from_env()
