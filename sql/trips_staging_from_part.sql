-- trips_staging: the trips rows of one pass, from the Parquet part a worker computed
-- (pipelines.warehouse.parts), for sql/trips_write.sql. Parameters: $path.
CREATE OR REPLACE TEMP TABLE trips_staging AS
SELECT * FROM read_parquet($path);
