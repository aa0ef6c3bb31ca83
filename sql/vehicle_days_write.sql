-- Replace the vehicle_days rows of the vehicle-days in vehicle_days_staging (a registered Arrow
-- table). Run inside one transaction (the caller opens it): a rerun replaces, never duplicates.
DELETE FROM vehicle_days
USING vehicle_days_staging AS s
WHERE vehicle_days.vehicle_id = s.vehicle_id
  AND vehicle_days.date = s.date;

INSERT INTO vehicle_days BY NAME
SELECT * REPLACE (CAST(date AS DATE) AS date), now() AS recorded_at FROM vehicle_days_staging;
