-- telemetry_quarantine: a copy of the lake's quarantine list (vehicle-days left out of every query),
-- taken when the telemetry view is refreshed, so the view works without the file and in the
-- published copy. Parameter: $paths, every shard's object (lake_root/quarantine/telemetry_1hz/shard=<S>.parquet).
CREATE OR REPLACE TABLE telemetry_quarantine AS
SELECT CAST(vehicle_id AS VARCHAR) AS vehicle_id, CAST(date AS DATE) AS date, CAST(reason AS VARCHAR) AS reason
FROM read_parquet($paths);
