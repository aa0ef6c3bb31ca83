"""Every ``sql`` block of docs/warehouse.md runs against a small published warehouse and answers."""

from __future__ import annotations

import re
from pathlib import Path

import duckdb
import pytest

from pipelines.warehouse import Warehouse

from .scenario import D_NEXT, D_PREV, D, build_days

DOC = Path(__file__).resolve().parents[2] / "docs" / "warehouse.md"
QUERIES = re.findall(r"```sql\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)


@pytest.fixture
def published(wh: Warehouse, lake: Path) -> tuple[Path, str]:
    build_days(wh, lake, [D_PREV, D, D_NEXT])
    with wh.connect() as con:
        excluded = con.execute("SELECT max(trip_id) FROM trips WHERE date = $d", {"d": D}).fetchone()[0]
        con.execute(
            "INSERT INTO screening (run_id, model, iteration, trip_id, std_resid, cooks_d, candidate,"
            " evidence, decision, reason, decided_by) VALUES"
            " ('r1', 'hybrid', 1, $t, 3.1, 0.2, true, 'lapse', 'exclude', 'lapse over a current peak', 'evidence'),"
            " ('r1', 'hybrid', 1, $k, 2.2, 0.1, true, '', 'keep', 'mountain drive, data fine', 'evidence')",
            {"t": excluded, "k": excluded.replace(excluded[-7:], "000000Z")},
        )
        con.execute("INSERT INTO trip_notes (trip_id, note) VALUES ($t, 'tunnel')", {"t": excluded})
        # What the ingest stage records: the vehicle's last day quarantined.
        con.execute(
            "INSERT INTO vehicle_days BY NAME SELECT * FROM (VALUES"
            " ('v1', $d, 's00', 'ok', NULL, 86400, 2, 'ab', 'r1', '0', now()),"
            " ('v1', $n, 's00', 'quarantined', 'crc_pass_rate', 86400, 2, 'cd', 'r1', '0', now()))"
            " AS t(vehicle_id, date, shard, status, reason, rows, files, files_fingerprint, run_id,"
            " code_version, recorded_at)",
            {"d": D, "n": D_NEXT},
        )
    return wh.publish(), excluded


def test_page_has_the_required_examples() -> None:
    text = "\n".join(QUERIES)
    assert len(QUERIES) >= 3
    assert "wh_per_km" in text and "regen" in text and "decision = 'exclude'" in text


@pytest.mark.parametrize("query", QUERIES, ids=[f"q{i}" for i in range(len(QUERIES))])
def test_query_runs_and_answers(published: tuple[Path, str], query: str) -> None:
    path, _ = published
    con = duckdb.connect(str(path), read_only=True)
    try:
        rows = con.execute(query).fetchall()
    finally:
        con.close()
    assert rows


def test_excluded_query_names_the_excluded_trip(published: tuple[Path, str]) -> None:
    path, excluded = published
    query = next(q for q in QUERIES if "decision = 'exclude'" in q)
    con = duckdb.connect(str(path), read_only=True)
    try:
        cur = con.execute(query)
        cols = [c[0] for c in cur.description]
        rows = [dict(zip(cols, r, strict=True)) for r in cur.fetchall()]
        wh_km = con.execute(
            "SELECT 1000 * sum(energy_kwh) / sum(distance_km) FROM trips WHERE distance_km > 1"
        ).fetchone()[0]
        by_month = con.execute(QUERIES[0]).fetchall()
    finally:
        con.close()
    assert [(r["trip_id"], r["reason"], r["analyst_note"]) for r in rows] == [
        (excluded, "lapse over a current peak", "tunnel")
    ]
    km = sum(r[3] for r in by_month)
    assert sum(r[3] * r[4] for r in by_month) / km == pytest.approx(wh_km, rel=1e-2)
