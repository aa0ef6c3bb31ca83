-- Replace the segments of the given vehicle-days with segments_staging, inside the caller's
-- transaction. Parameters: $vehicle_id, $days DATE[].
DELETE FROM segments
WHERE vehicle_id = $vehicle_id
  AND date IN (SELECT unnest($days::DATE[]));

INSERT INTO segments BY NAME
SELECT * FROM segments_staging;
