-- Replace the trips of the given vehicle-days with trips_staging. Run inside one transaction (the
-- caller opens it), so a reader of this database sees either the old or the new trips of a day.
-- Parameters: $vehicle_id, $days DATE[].
DELETE FROM trips
WHERE vehicle_id = $vehicle_id
  AND date IN (SELECT unnest($days::DATE[]));

INSERT INTO trips BY NAME
SELECT * FROM trips_staging;
