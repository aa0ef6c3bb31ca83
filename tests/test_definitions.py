"""The code location loads, and its graph cannot drift silently: a snapshot of what it defines."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import dagster as dg

SNAPSHOT = Path(__file__).parent / "snapshots" / "definitions.json"


def describe(defs: dg.Definitions) -> dict:
    """Asset keys with their partitioning and dependencies, checks, what each job selects, schedules
    with their crons and jobs, sensors with their jobs, and where the daily partitions start."""
    graph = defs.resolve_asset_graph()
    assets = {}
    for key in sorted(graph.get_all_asset_keys(), key=lambda k: k.to_user_string()):
        node = graph.get(key)
        partitions = node.partitions_def
        dims = getattr(partitions, "partitions_defs", None)
        assets[key.to_user_string()] = {
            "partitions": type(partitions).__name__ if partitions else None,
            "dimensions": [d.name for d in dims] if dims else None,
            "deps": sorted(k.to_user_string() for k in node.parent_keys),
            "materializable": node.is_materializable,
            "checks": sorted(c.name for c in node.check_keys),
        }
    jobs = {}
    for job in sorted(defs.resolve_all_job_defs(), key=lambda j: j.name):
        if job.name.startswith("__"):
            continue
        layer = job.asset_layer
        jobs[job.name] = {
            "assets": sorted(k.to_user_string() for k in layer.selected_asset_keys),
            "checks": sorted(
                f"{c.asset_key.to_user_string()}:{c.name}" for c in layer.asset_graph.asset_check_keys
            ),
            "partitioned": job.partitions_def is not None,
        }
    daily = graph.get(dg.AssetKey("telemetry_1hz")).partitions_def.get_partitions_def_for_dimension("date")
    return {
        "assets": assets,
        "jobs": jobs,
        "schedules": {
            s.name: {"cron": s.cron_schedule, "job": s.job_name, "timezone": s.execution_timezone}
            for s in sorted(defs.schedules or [], key=lambda s: s.name)
        },
        "sensors": {
            s.name: {"jobs": sorted(t.job_name for t in s.targets)}
            for s in sorted(defs.sensors or [], key=lambda s: s.name)
        },
        "daily_partitions": {"start": daily.start.date().isoformat(), "timezone": daily.timezone},
    }


def test_definitions_match_snapshot() -> None:
    from assets.definitions import defs

    current = describe(defs)
    if os.environ.get("UPDATE_SNAPSHOTS") == "1":
        SNAPSHOT.write_text(json.dumps(current, indent=2, ensure_ascii=False) + "\n")
    expected = json.loads(SNAPSHOT.read_text())
    assert current == expected, "the asset graph changed: review it, then rerun with UPDATE_SNAPSHOTS=1"


def test_definitions_validate() -> None:
    from assets.definitions import defs

    dg.Definitions.validate_loadable(defs)


def test_definitions_read_no_data_at_load(tmp_path: Path) -> None:
    """The partitions start on a literal date: definitions loaded beside old data do not move."""
    landing = tmp_path / "landing" / "leaf01"
    landing.mkdir(parents=True)
    (landing / "leaf01_2009-03-01.log").write_text("(1235865600.000000) can0 1DB#0000000000000000\n")
    env = {**os.environ, "EV_ENERGY_LANDING": str(tmp_path / "landing"), "EV_ENERGY_HOME": str(tmp_path)}
    env.pop("EV_ENERGY_START_DATE", None)
    code = (
        "from assets.definitions import defs; import dagster as dg; "
        "d = defs.resolve_asset_graph().get(dg.AssetKey('trips')).partitions_def"
        ".get_partitions_def_for_dimension('date'); print(d.start.date())"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == json.loads(SNAPSHOT.read_text())["daily_partitions"]["start"]
    assert not (tmp_path / ".state").exists(), "loading the definitions must not index the landing zone"


def test_loading_the_definitions_imports_no_model_or_report_library() -> None:
    """Every Dagster process loads the definitions (each step of a multiprocess run, the UI's code
    server, the daemon): scipy, statsmodels and matplotlib belong to the model and report steps only,
    which import them when they run (about 1.5 s and 85 MB of each process's start otherwise)."""
    code = (
        "import sys; from assets.definitions import defs; defs.get_repository_def(); "
        "heavy = ('scipy', 'statsmodels', 'matplotlib', 'pipelines.models.api', 'pipelines.report.html'); "
        "print(sorted(m for m in heavy if m in sys.modules)); "
        "from pipelines.models import fit_all; from pipelines.report import build_report; "
        "print(fit_all.__module__, build_report.__module__, 'scipy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded, used = out.stdout.strip().splitlines()
    assert loaded == "[]", f"loaded with the definitions: {loaded}"
    # the package's names still resolve, to the modules that define them, loading them then
    assert used == "pipelines.models.api pipelines.report.html True"


def test_partitions_are_date_by_shard_with_the_configured_shards() -> None:
    """Shard-day partitions: a key per local day and shard, never per vehicle; the shards come from
    EV_ENERGY_SHARDS at load (fixed at deploy), read in a fresh interpreter."""
    from assets.partitions import shard_day_key, shard_day_partitions

    assert [d.name for d in shard_day_partitions.partitions_defs] == ["date", "shard"]
    shards = shard_day_partitions.get_partitions_def_for_dimension("shard").get_partition_keys()
    assert shards == [f"s{i:02d}" for i in range(16)]
    from datetime import date

    assert str(shard_day_key("s03", date(2013, 1, 5))) == "2013-01-05|s03"
    env = {**os.environ, "EV_ENERGY_SHARDS": "4"}
    code = (
        "from assets.partitions import shard_day_partitions as p; "
        "print(p.get_partitions_def_for_dimension('shard').get_partition_keys())"
    )
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['s00', 's01', 's02', 's03']"
