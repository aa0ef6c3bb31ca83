-- segments_staging: the segments rows of one pass, from the Parquet part a worker computed
-- (pipelines.warehouse.parts), for sql/segments_write.sql. Parameters: $path.
CREATE OR REPLACE TEMP TABLE segments_staging AS
SELECT * FROM read_parquet($path);
