-- 1 Hz rows for the report's four-quadrant plot: a row is kept when a hash of its key (vehicle, second)
-- falls below the sample's share of the lake's rows, $per_million of every million. Why not a reservoir:
-- a reservoir keeps the whole sample while it reads the lake in one pass (1.0 s and about 230 MiB on
-- the two-year default); the hash is a filter every thread applies to its own files (0.3 s), keeps the
-- same rows on every rerun, and a new day adds its own rows without redrawing the older days'.
SELECT accel_mps2, battery_power_kw, speed_kmh
FROM telemetry
WHERE accel_mps2 IS NOT NULL AND battery_power_kw IS NOT NULL
  AND hash(vehicle_id, ts) % 1000000 < $per_million
ORDER BY vehicle_id, ts;
