-- The rows the trips GX suite (expectations/trips.json) validates: the trips of the given
-- vehicle-days plus the derived net consumption wh_per_km (Wh/km) the suite bounds.
-- Parameters: $vehicle_id, $days DATE[].
SELECT *, 1000 * energy_kwh / distance_km AS wh_per_km
FROM trips
WHERE vehicle_id = $vehicle_id
  AND date IN (SELECT unnest($days::DATE[]))
ORDER BY start_ts;
