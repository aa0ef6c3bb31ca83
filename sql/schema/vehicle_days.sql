-- vehicle_days: what became of each vehicle-day the ingest stage processed (docs/warehouse.md).
-- Per-vehicle state lives here, not in Dagster: partitions are shard-days (assets/partitions.py).
-- Idempotent: run by Warehouse.connect() on every open.
CREATE TABLE IF NOT EXISTS vehicle_days (
    vehicle_id         VARCHAR NOT NULL,
    date               DATE NOT NULL,
    shard              VARCHAR NOT NULL,
    status             VARCHAR NOT NULL,
    reason             VARCHAR,
    rows               BIGINT NOT NULL,
    files              INTEGER NOT NULL,
    files_fingerprint  VARCHAR,
    run_id             VARCHAR NOT NULL,
    code_version       VARCHAR NOT NULL,
    recorded_at        TIMESTAMPTZ NOT NULL,
    PRIMARY KEY (vehicle_id, date)
);
COMMENT ON TABLE vehicle_days IS 'One row per vehicle and local day the ingest stage last processed: its status, why, and which run and files made it. A rerun replaces the row.';
COMMENT ON COLUMN vehicle_days.vehicle_id IS 'Vehicle identifier (its landing folder)';
COMMENT ON COLUMN vehicle_days.date IS 'Local day (the vehicle''s time zone)';
COMMENT ON COLUMN vehicle_days.shard IS 'Partition shard of the vehicle (s00...; stable hash of vehicle_id, EV_ENERGY_SHARDS)';
COMMENT ON COLUMN vehicle_days.status IS 'ok (telemetry written), quarantined (failed its expectations or unreadable), empty (no data in the uploads), refused (the vehicle folder could not be read)';
COMMENT ON COLUMN vehicle_days.reason IS 'Why the day is not ok (NULL when ok)';
COMMENT ON COLUMN vehicle_days.rows IS 'Telemetry rows (seconds) written for the day';
COMMENT ON COLUMN vehicle_days.files IS 'Upload files the day was built from';
COMMENT ON COLUMN vehicle_days.files_fingerprint IS 'Digest of those files (name, size, modification time); NULL when none';
COMMENT ON COLUMN vehicle_days.run_id IS 'Dagster run that processed the day last';
COMMENT ON COLUMN vehicle_days.code_version IS 'ev-energy version of that run';
COMMENT ON COLUMN vehicle_days.recorded_at IS 'When the row was written (UTC)';
