"""The code location loads, and its graph cannot drift silently: a snapshot of what it defines."""

from __future__ import annotations

import json
import os
from pathlib import Path

import dagster as dg

SNAPSHOT = Path(__file__).parent / "snapshots" / "definitions.json"


def describe(defs: dg.Definitions) -> dict:
    """Asset keys with their partitioning and dependencies, checks, jobs, schedules and sensors."""
    graph = defs.resolve_asset_graph()
    assets = {}
    for key in sorted(graph.get_all_asset_keys(), key=lambda k: k.to_user_string()):
        node = graph.get(key)
        partitions = node.partitions_def
        assets[key.to_user_string()] = {
            "partitions": type(partitions).__name__ if partitions else None,
            "deps": sorted(k.to_user_string() for k in node.parent_keys),
            "materializable": node.is_materializable,
            "checks": sorted(c.name for c in node.check_keys),
        }
    return {
        "assets": assets,
        "jobs": sorted(j.name for j in defs.resolve_all_job_defs() if not j.name.startswith("__")),
        "schedules": sorted(s.name for s in defs.schedules or []),
        "sensors": sorted(s.name for s in defs.sensors or []),
    }


def test_definitions_match_snapshot() -> None:
    from pipelines.definitions import defs

    current = describe(defs)
    if os.environ.get("UPDATE_SNAPSHOTS") == "1":
        SNAPSHOT.write_text(json.dumps(current, indent=2, ensure_ascii=False) + "\n")
    expected = json.loads(SNAPSHOT.read_text())
    assert current == expected, "the asset graph changed: review it, then rerun with UPDATE_SNAPSHOTS=1"


def test_definitions_validate() -> None:
    from pipelines.definitions import defs

    dg.Definitions.validate_loadable(defs)


def test_vehicle_day_partitions_are_vehicle_by_date() -> None:
    from pipelines.partitions import vehicle_day_partitions

    names = [d.name for d in vehicle_day_partitions.partitions_defs]
    assert names == ["date", "vehicle"]
