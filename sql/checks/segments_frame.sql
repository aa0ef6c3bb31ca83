-- The rows the segments GX suite (expectations/segments.json) validates: the segments of the given
-- vehicle-days plus the derived mean battery power mean_power_kw (kW) the suite bounds.
-- Parameters: $vehicle_id, $days DATE[].
SELECT *, energy_kwh / duration_h AS mean_power_kw
FROM segments
WHERE vehicle_id = $vehicle_id
  AND date IN (SELECT unnest($days::DATE[]))
ORDER BY trip_id, segment_minutes, segment_index;
