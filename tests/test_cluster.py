"""A small fleet through the cluster engine gives what one machine gives.

Two simulated Leafs over two days run twice: in-process with everything on local disk (`ev-energy
run`), and as a cluster would run them: a Postgres Dagster instance, runs queued by the daemon and
launched on Celery workers through Redis, the lake and ``published/`` on an S3 endpoint (moto's server),
the warehouse on the workers' local disk. Trips and segments must be identical to the bit, the model
tables to a relative 1e-9 (their sums follow the order the workers finished in).

The servers are started by the test itself (``tests/services.py``); without them it is skipped with the
reason, except under ``CI=true``, where it must run.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from datetime import date
from pathlib import Path

import pytest
import s3fs
from cluster import CELERY_TASK_TAG, cluster_env, run_fleet, running_cluster
from services import S3, Postgres, ServiceUnavailable, postgres_server, redis_server, s3_server, temp_root

from assets.runner import run_pipeline
from pipelines import settings
from pipelines.integrity import compare_homes
from pipelines.simulate import simulate

# Two full runs and a cluster's start: about 4 min on an idle 2-core machine, 10 at a load of 9.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1500)]

START, END = date(2013, 3, 4), date(2013, 3, 5)
BUCKET = "ev-energy-cluster"
MODEL_TABLES = ("screening", "fits", "coefficients", "predictions", "accuracy")


@pytest.fixture(scope="module")
def servers() -> Iterator[tuple[Path, str, Postgres, S3]]:
    """Redis, PostgreSQL and an S3 endpoint on 127.0.0.1, for this module."""
    with contextlib.ExitStack() as stack:
        try:
            root = stack.enter_context(temp_root())
            broker = stack.enter_context(redis_server(root))
            postgres = stack.enter_context(postgres_server(root))
            s3 = stack.enter_context(s3_server(root))
        except ServiceUnavailable as exc:
            if os.environ.get("CI") == "true":
                pytest.fail(f"CI must run the cluster test, but a server did not start: {exc}")
            pytest.skip(f"cluster test skipped: {exc}")
        s3.make_bucket(BUCKET)
        yield root, broker, postgres, s3


def test_small_fleet_on_celery_and_s3_matches_the_local_run(
    servers: tuple[Path, str, Postgres, S3], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _root, broker, postgres, s3 = servers
    landing = tmp_path / "landing"
    simulate(landing, tmp_path / "truth", vehicles=2, start=START, end=END, seed=17, progress=False)
    vehicles = sorted(p.name for p in landing.iterdir() if p.is_dir())

    local_home = tmp_path / "local"
    monkeypatch.setenv("EV_ENERGY_INGEST_WORKERS", "1")
    local = run_pipeline(landing, local_home)
    assert local.success

    env = cluster_env(tmp_path, landing, broker, postgres, s3, BUCKET)
    # This process reads the instance and the bucket too, so it shares the cluster's environment.
    for name, value in env.items():
        if name.startswith(("DAGSTER_", "EV_ENERGY_", "AWS_")):
            monkeypatch.setenv(name, value)
    with running_cluster(env, tmp_path, workers=2) as cluster:
        runs, _seconds = run_fleet(cluster, dict.fromkeys(vehicles, (START, END)))
        failed = [(r.job_name, r.run_id[:8], r.status.value) for r in runs if r.status.value != "SUCCESS"]
        assert not failed, f"runs failed (logs in {cluster.logs}): {failed}"
        # Each run went through the broker to a worker, not through the daemon's own process.
        assert all(CELERY_TASK_TAG in r.tags for r in runs)

    remote = settings.home_location(env["EV_ENERGY_HOME"])
    inputs = compare_homes(local_home, remote, tables=("trips", "segments"))
    assert {t: d for t, (_, _, d) in inputs.items() if d} == {}
    # The workers write the shards' trips in the order they finish; the model stage reads them in key
    # order (pipelines.warehouse.store.read_table), so its tables are the local run's to the bit.
    models = compare_homes(local_home, remote, tables=MODEL_TABLES, rtol=0)
    assert {t: d for t, (_, _, d) in models.items() if d} == {}
    assert inputs["trips"][0] > 0 and models["coefficients"][0] > 0

    # The lake and the published files are objects in the bucket; nothing of them on the local disk.
    fs = s3fs.S3FileSystem(endpoint_url=s3.endpoint, key=s3.key, secret=s3.secret, skip_instance_cache=True)
    objects = fs.find(f"{BUCKET}/home")
    local_lake = sorted((local_home / "lake" / "telemetry_1hz").rglob("*.parquet"))
    remote_lake = [o for o in objects if "/lake/telemetry_1hz/" in o]
    assert len(remote_lake) == len(local_lake) > 0
    assert f"{BUCKET}/home/published/coefficients.csv" in objects
    assert f"{BUCKET}/home/published/report.html" in objects
    assert not (Path(env["EV_ENERGY_WAREHOUSE"]) / "lake").exists()
    assert (Path(env["EV_ENERGY_WAREHOUSE"]) / "warehouse.duckdb").is_file()
