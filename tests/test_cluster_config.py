"""The cluster's configuration: the executor, the workers' Celery app and the instance yaml agree on one
broker taken from the environment (never Celery's default of RabbitMQ on localhost), and the cluster and
Kubernetes instance files are valid Dagster instance configuration."""

from __future__ import annotations

import importlib
import shutil
from datetime import date
from pathlib import Path

import pytest
import yaml
from dagster._core.instance.config import dagster_instance_config

from assets.execution import executor_from_env
from assets.partitions import SHARD_TAG, partition_range_tags
from pipelines import settings

BROKER = "redis://broker.example:6390/0"


def test_the_celery_executor_uses_the_configured_broker(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("EV_ENERGY_EXECUTOR", "celery")
    monkeypatch.setenv("EV_ENERGY_CELERY_BROKER", BROKER)
    monkeypatch.delenv("EV_ENERGY_CELERY_BACKEND", raising=False)
    config = executor_from_env().apply_config_mapping({}).value["config"]
    assert (config["broker"], config["backend"]) == (BROKER, "redis://broker.example:6390/1")


def test_the_workers_listen_where_the_launcher_sends(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("EV_ENERGY_CELERY_BROKER", BROKER)
    monkeypatch.setenv("EV_ENERGY_CELERY_BACKEND", "redis://broker.example:6390/4")
    import assets.worker

    worker = importlib.reload(assets.worker)
    assert worker.app.conf.broker_url == BROKER
    assert worker.app.conf.result_backend == "redis://broker.example:6390/4"
    assert {"execute_job", "resume_job", "execute_plan"} <= set(worker.app.tasks)
    launcher = yaml.safe_load(settings.DAGSTER_POSTGRES_YAML.read_text())["run_launcher"]
    assert launcher["class"] == "CeleryRunLauncher"
    assert launcher["config"]["broker"] == {"env": "EV_ENERGY_CELERY_BROKER"}
    assert launcher["config"]["backend"] == {"env": "EV_ENERGY_CELERY_BACKEND"}
    assert launcher["config"]["default_queue"] == worker.QUEUE


@pytest.mark.parametrize("name", ["dagster-postgres.yaml", "dagster-k8s.yaml"])
def test_the_cluster_instance_files_are_valid(name: str, tmp_path: Path) -> None:
    shutil.copy(settings.REPO_ROOT / "deploy" / name, tmp_path / "dagster.yaml")
    config, _ = dagster_instance_config(str(tmp_path))
    assert config["run_coordinator"]["class"] == "QueuedRunCoordinator"
    assert config["run_monitoring"]["enabled"] is True
    assert config["run_retries"]["enabled"] is True
    # A lost worker is retried; a step that failed on its data is not (it would fail again).
    assert config["run_retries"]["retry_on_asset_or_op_failure"] is False
    assert config["concurrency"]["pools"]["default_limit"] == 1  # the warehouse pool: one writer
    # One run per shard at a time across the cluster: its runs rewrite the same shard-day objects.
    limits = config["concurrency"]["runs"]["tag_concurrency_limits"]
    assert {"key": SHARD_TAG, "value": {"applyLimitPerUniqueValue": True}, "limit": 1} in limits
    assert partition_range_tags("s03", date(2013, 1, 1), date(2013, 1, 2))[SHARD_TAG] == "s03"


def test_a_new_dagster_home_is_seeded_by_ev_energy_instance(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "pg"))
    monkeypatch.setenv("EV_ENERGY_INSTANCE", "postgres")
    seeded = settings.prepare_dagster_home() / "dagster.yaml"
    assert seeded.read_text() == settings.DAGSTER_POSTGRES_YAML.read_text()
    monkeypatch.setenv("DAGSTER_HOME", str(tmp_path / "local"))
    monkeypatch.delenv("EV_ENERGY_INSTANCE")
    assert (settings.prepare_dagster_home() / "dagster.yaml").read_text() == settings.DAGSTER_YAML.read_text()
