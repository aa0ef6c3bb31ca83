-- warehouse_info: facts about the build, set by Warehouse.publish() (published_at, ...).
CREATE TABLE IF NOT EXISTS warehouse_info (key VARCHAR PRIMARY KEY, value VARCHAR);
COMMENT ON TABLE warehouse_info IS 'Facts about this copy of the warehouse: published_at (UTC ISO time of the publish), lake_root (the Parquet lake the telemetry view reads), schema_digest (SHA-256 of the sql/schema files it was created with)';
COMMENT ON COLUMN warehouse_info.key IS 'Name of the fact';
COMMENT ON COLUMN warehouse_info.value IS 'Value, as text';
