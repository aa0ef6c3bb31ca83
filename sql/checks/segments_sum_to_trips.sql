-- Cross-table check: for every trip and every segment length, the additive quantities of its segments
-- add up to the trip's (n_samples to the trip's minus its start row). Returns the offending
-- (trip, length, quantity) rows; no row means the check passes. A trip without segments of a length
-- shows up with segments_value NULL. Tolerance: 1e-9 absolute + 1e-6 relative (float summation order).
WITH lengths AS (
    SELECT unnest([2, 5, 10]) AS segment_minutes
),
seg AS (
    SELECT
        trip_id, segment_minutes,
        sum(n_samples) + 1 AS n_samples, sum(duration_h) AS duration_h, sum(distance_km) AS distance_km,
        sum(aero) AS aero, sum(kinetic) AS kinetic, sum(kinetic_pos) AS kinetic_pos,
        sum(kinetic_neg) AS kinetic_neg, sum(climb_m) AS climb_m, sum(descent_m) AS descent_m,
        sum(energy_kwh) AS energy_kwh, sum(traction_kwh) AS traction_kwh, sum(regen_kwh) AS regen_kwh
    FROM segments
    GROUP BY trip_id, segment_minutes
),
trip_long AS (
    UNPIVOT (
        SELECT trip_id, CAST(n_samples AS DOUBLE) AS n_samples, duration_h, distance_km, aero, kinetic,
               kinetic_pos, kinetic_neg, climb_m, descent_m, energy_kwh, traction_kwh, regen_kwh
        FROM trips
    ) ON COLUMNS(* EXCLUDE (trip_id)) INTO NAME quantity VALUE trip_value
),
seg_long AS (
    UNPIVOT (
        SELECT trip_id, segment_minutes, CAST(n_samples AS DOUBLE) AS n_samples, duration_h, distance_km,
               aero, kinetic, kinetic_pos, kinetic_neg, climb_m, descent_m, energy_kwh, traction_kwh,
               regen_kwh
        FROM seg
    ) ON COLUMNS(* EXCLUDE (trip_id, segment_minutes)) INTO NAME quantity VALUE segments_value
)
SELECT t.trip_id, l.segment_minutes, t.quantity, t.trip_value, s.segments_value
FROM trip_long AS t
CROSS JOIN lengths AS l
LEFT JOIN seg_long AS s
    ON s.trip_id = t.trip_id AND s.segment_minutes = l.segment_minutes AND s.quantity = t.quantity
WHERE s.segments_value IS NULL
   OR abs(s.segments_value - t.trip_value) > 1e-9 + 1e-6 * abs(t.trip_value)
ORDER BY t.trip_id, l.segment_minutes, t.quantity;
