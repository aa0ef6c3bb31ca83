-- The telemetry view over the lake's Parquet partitions, quarantined vehicle-days left out.
-- DuckDB cannot prepare CREATE VIEW, so the one value here, the lake glob, is written into the text by
-- pipelines.warehouse.store as a quoted string literal (quotes doubled), never spliced raw.
CREATE OR REPLACE VIEW telemetry AS
SELECT t.* EXCLUDE (shard)
-- quality_flags is new in ingest-2: the empty relation gives it (NULL) to a lake of older partitions
FROM (
    FROM read_parquet($lake_glob, hive_partitioning = true, union_by_name = true)
    UNION ALL BY NAME
    SELECT CAST(NULL AS INTEGER) AS quality_flags WHERE false
) AS t
WHERE NOT EXISTS (SELECT 1 FROM telemetry_quarantine AS q
                  WHERE q.vehicle_id = t.vehicle_id AND q.date = t.date);
