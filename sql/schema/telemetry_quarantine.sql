-- Empty quarantine list until the telemetry view is first refreshed (sql/telemetry_quarantine.sql).
CREATE TABLE IF NOT EXISTS telemetry_quarantine (vehicle_id VARCHAR, date DATE, reason VARCHAR);
COMMENT ON TABLE telemetry_quarantine IS 'Vehicle-days of telemetry_1hz that failed validation (copy of the shards'' lake/quarantine/telemetry_1hz/shard=*.parquet at the last refresh); the telemetry view and all trips leave them out.';
COMMENT ON COLUMN telemetry_quarantine.vehicle_id IS 'Vehicle identifier';
COMMENT ON COLUMN telemetry_quarantine.date IS 'Local day of the quarantined partition';
COMMENT ON COLUMN telemetry_quarantine.reason IS 'Why the partition was quarantined';
