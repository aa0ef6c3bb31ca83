"""The filesystem layer: an ``s3://`` HOME behaves like a local one for the lake, quarantine and published files.

The S3 tests run against moto's server, started here on 127.0.0.1 (``tests/services.py``); without it
they are skipped with the reason, except under ``CI=true``.
"""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator
from datetime import UTC, date, datetime, timedelta
from pathlib import Path

import duckdb
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from services import S3, ServiceUnavailable, s3_server, temp_root

from pipelines import settings
from pipelines.ingest.lake import (
    TELEMETRY_SCHEMA,
    ShardDayWriter,
    migrate_lake,
    read_reports,
    vehicle_rows,
    write_partition,
)
from pipelines.layout import HomeLayout
from pipelines.objectstore import ObjectPath, register
from pipelines.quality import quarantine
from pipelines.shards import shard_of
from pipelines.storage import atomic_path, atomic_write_text
from pipelines.warehouse.lake import telemetry_files
from pipelines.warehouse.store import Warehouse


def test_object_paths_compose_like_paths() -> None:
    home = ObjectPath("s3://bucket/some/home/")
    part = home / "lake" / "telemetry_1hz" / "vehicle=v1" / "date=2013-01-05" / "part-0.parquet"
    assert str(part) == "s3://bucket/some/home/lake/telemetry_1hz/vehicle=v1/date=2013-01-05/part-0.parquet"
    assert (part.name, part.suffix, part.key.split("/")[0]) == ("part-0.parquet", ".parquet", "bucket")
    assert part.parent.name == "date=2013-01-05"
    assert part.with_name("report.json").name == "report.json"
    assert part == ObjectPath(str(part)) and len({part, ObjectPath(str(part))}) == 1
    for bad in ("s3://", "gs://bucket/x", "s3://bucket//x", "/tmp/x"):
        with pytest.raises(ValueError, match="object-store URI"):
            ObjectPath(bad)


def test_a_remote_home_keeps_its_posix_files_in_the_warehouse_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("EV_ENERGY_WAREHOUSE", str(tmp_path / "wh"))
    monkeypatch.setenv("EV_ENERGY_S3_ENDPOINT", "http://127.0.0.1:9")
    monkeypatch.setenv("EV_ENERGY_HOME", "s3://fleet/home")
    home = settings.home_dir()
    assert isinstance(home, ObjectPath) and home.endpoint == "http://127.0.0.1:9"
    layout = HomeLayout(home)
    assert str(layout.lake.partition("v1", date(2013, 1, 5))).startswith("s3://fleet/home/lake/")
    assert str(layout.published_dir) == "s3://fleet/home/published"
    for local in (layout.warehouse, layout.build_db, layout.file_index("v1"), layout.dagster_home):
        assert local.is_relative_to(tmp_path / "wh")
    assert layout.written_trees == [layout.state_dir, layout.build_dir]  # no temporary objects to sweep
    with pytest.raises(ValueError, match="EV_ENERGY_WAREHOUSE"):
        _ = HomeLayout(ObjectPath("s3://fleet/home")).warehouse
    with pytest.raises(ValueError, match="object-store URI"):
        HomeLayout("s3://fleet/home")  # type: ignore[arg-type]  # a URI must come through settings
    monkeypatch.setenv("EV_ENERGY_HOME", str(tmp_path / "h"))
    assert HomeLayout(settings.home_dir()).warehouse == tmp_path / "h" / "warehouse.duckdb"


def test_the_celery_broker_is_configured_never_rabbitmq_on_localhost(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("EV_ENERGY_CELERY_BROKER", raising=False)
    monkeypatch.delenv("EV_ENERGY_CELERY_BACKEND", raising=False)
    assert settings.celery_broker() == "redis://127.0.0.1:6379/0"
    assert settings.celery_backend() == "redis://127.0.0.1:6379/1"
    monkeypatch.setenv("EV_ENERGY_CELERY_BROKER", "redis://broker:6380/3")
    assert settings.celery_backend() == "redis://broker:6380/1"
    monkeypatch.setenv("EV_ENERGY_CELERY_BROKER", "amqp://mq//")
    assert settings.celery_backend() == "rpc://"
    monkeypatch.setenv("EV_ENERGY_CELERY_BACKEND", "redis://other/2")
    assert settings.celery_backend() == "redis://other/2"
    monkeypatch.setenv("EV_ENERGY_INSTANCE", "mysql")
    with pytest.raises(ValueError, match="EV_ENERGY_INSTANCE"):
        settings.instance_kind()


@pytest.fixture(scope="module")
def s3() -> Iterator[S3]:
    with contextlib.ExitStack() as stack:
        try:
            root = stack.enter_context(temp_root())
            server = stack.enter_context(s3_server(root))
        except ServiceUnavailable as exc:
            if os.environ.get("CI") == "true":
                pytest.fail(f"CI must run the object-store tests, but moto's server did not start: {exc}")
            pytest.skip(f"object-store tests skipped: {exc}")
        server.make_bucket("lake")
        yield server


@pytest.fixture
def home(s3: S3, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> ObjectPath:
    """A fresh remote HOME in the bucket, with its local folder in tmp_path."""
    for name, value in s3.env().items():
        monkeypatch.setenv(name, value)
    monkeypatch.setenv("EV_ENERGY_WAREHOUSE", str(tmp_path / "wh"))
    location = settings.home_location(f"s3://lake/{uuid.uuid4().hex[:8]}")
    assert isinstance(location, ObjectPath)
    return location


def test_objects_are_written_whole_and_replaced(home: ObjectPath) -> None:
    target = home / "published" / "coefficients.md"
    assert not target.exists()
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two" and target.is_file() and target.stat().st_size == 3
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("the writer fails before the PUT")
    assert target.read_text() == "two"  # nothing was uploaded
    assert [p.name for p in (home / "published").glob("*")] == ["coefficients.md"]
    target.unlink()
    target.unlink(missing_ok=True)
    with pytest.raises(FileNotFoundError):
        target.unlink()


def _day(vehicle: str, day: date, rows: int) -> pa.Table:
    start = datetime(day.year, day.month, day.day, 8, tzinfo=UTC)
    columns = {f.name: pa.nulls(rows, f.type) for f in TELEMETRY_SCHEMA}
    columns["vehicle_id"] = pa.array([vehicle] * rows)
    columns["ts"] = pa.array(
        [start + timedelta(seconds=i) for i in range(rows)], pa.timestamp("us", tz="UTC")
    )
    columns["speed_kmh"] = pa.array([float(i) for i in range(rows)])
    return pa.table(columns, schema=TELEMETRY_SCHEMA)


def test_the_lake_and_quarantine_on_s3_read_as_they_do_on_disk(home: ObjectPath) -> None:
    lake = HomeLayout(home).lake.root
    days = [date(2013, 1, 5), date(2013, 1, 6), date(2013, 1, 7)]
    for i, day in enumerate(days):
        write_partition(lake, "v1", day, _day("v1", day, 10 + i), {"day": str(day)})
    write_partition(lake, "v1", days[2], _day("v1", days[2], 0), {"day": "empty now"})  # removes the object
    quarantine.update(
        lake, validated=[("v1", days[1])], entries=[quarantine.QuarantineEntry("v1", days[1], "bad")]
    )
    assert quarantine.load(lake).column("reason").to_pylist() == ["bad"]

    files = telemetry_files(lake, "v1", days)
    assert files == [str(HomeLayout(home).lake.partition("v1", days[0]))]  # day 2 quarantined, day 3 empty
    with pq.ParquetFile(ObjectPath(files[0], endpoint=home.endpoint).open("rb")) as f:
        assert f.metadata.num_rows == 10

    # DuckDB reads the same objects through fsspec (no httpfs), as the warehouse's connection does.
    warehouse = Warehouse(home)
    with warehouse.connect() as con:
        assert con.execute("SELECT count(*) FROM read_parquet($f)", {"f": files}).fetchone() == (10,)
        warehouse.refresh_telemetry_view(con, lake)
        assert con.execute("SELECT count(*), count(DISTINCT date) FROM telemetry").fetchone() == (10, 1)
    assert warehouse.build_path.is_relative_to(home.local)

    published = duckdb.connect(str(warehouse.publish()), read_only=True)
    register(published, home)  # the published view names s3:// objects: a reader registers the same fs
    assert published.execute("SELECT count(*) FROM telemetry").fetchone() == (10,)
    published.close()


def test_a_shard_day_object_is_put_once_per_stage_with_every_vehicle(
    home: ObjectPath, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Three vehicles of one shard over two days staged by one stage: one PUT per shard-day object
    (and one per reports object), each holding every vehicle, one row group per vehicle."""
    vehicles = [v for v in (f"car{i:03d}" for i in range(200)) if shard_of(v, 16) == 3][:3]
    monkeypatch.setenv("EV_ENERGY_SHARDS", "16")
    puts: list[str] = []
    upload = ObjectPath.upload
    monkeypatch.setattr(ObjectPath, "upload", lambda self, f: (puts.append(self.uri), upload(self, f))[1])
    lake = HomeLayout(home).lake
    days = [date(2013, 1, 5), date(2013, 1, 6)]
    writer = ShardDayWriter(lake.root, tmp_path / "staging")
    for v in vehicles:
        for i, day in enumerate(days):
            writer.add(v, day, _day(v, day, 5 + i), {"day": str(day)})
    assert puts == []  # nothing reaches the store before the stage flushes
    writer.flush()
    objects = [str(lake.shard_day(d, "s03")) for d in days]
    assert sorted(puts) == sorted(objects + [str(lake.shard_reports(d, "s03")) for d in days])
    for day, uri in zip(days, objects, strict=True):
        with ObjectPath(uri, endpoint=home.endpoint).open("rb") as handle:
            meta = pq.ParquetFile(handle).metadata
        assert meta.num_row_groups == 3 and meta.num_rows == 3 * (5 + days.index(day))
        assert set(read_reports(lake.root, day, "s03")) == set(vehicles)


def test_an_old_layout_lake_on_s3_migrates_into_shard_day_objects(home: ObjectPath) -> None:
    lake = HomeLayout(home).lake
    day = date(2013, 1, 5)
    for vehicle_id, n in (("leaf01", 4), ("leaf08", 6)):  # one shard (s12 of 16)
        folder = f"vehicle={vehicle_id}/date={day}"
        sink = pa.BufferOutputStream()
        pq.write_table(_day(vehicle_id, day, n), sink)
        (lake.telemetry_root / folder / "part-0.parquet").write_bytes(sink.getvalue().to_pybytes())
        (lake.root / "ingest_reports" / folder / "report.json").write_text(f'{{"rows": {n}}}')
    with pytest.raises(ValueError, match="migrate-lake"):
        lake.refuse_legacy()
    done = migrate_lake(lake.root)
    assert (done.files, done.reports, len(done.objects)) == (2, 2, 1)
    lake.refuse_legacy()  # nothing of the old layout is left
    path = lake.partition("leaf01", day)
    assert [len(vehicle_rows(path, v)) for v in ("leaf01", "leaf08")] == [4, 6]
    assert read_reports(lake.root, day, "s12") == {"leaf01": {"rows": 4}, "leaf08": {"rows": 6}}
