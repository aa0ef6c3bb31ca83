-- trips_staging: the trips already in `trips` of the given vehicle-days, for sql/segments.sql when
-- the segments of built trips are cut on the build database itself
-- (pipelines.warehouse.build.build_segments_range; the stage cuts them from the pass's own trips).
-- Parameters: $vehicle_id, $days DATE[].
CREATE OR REPLACE TEMP TABLE trips_staging AS
SELECT *
FROM trips
WHERE vehicle_id = $vehicle_id
  AND date IN (SELECT unnest($days::DATE[]));
