-- The derived columns of planned trips (ev-energy predict, macro inputs), by the formulas of
-- sql/trips.sql (the macros of sql/regressors.sql), so a planned trip equal to a recorded one gets
-- the recorded trip's regressors to the last bit.
-- Reads the registered frame `planned` (distance_km, duration_h, driving_h, mean_ambient_c,
-- hvac_share, ...), already checked by the caller; returns its columns in order plus the derived ones.
-- As in trips: the mean speed is over the driving time, the aux term over the whole time on.
SELECT
    *,
    mean_speed_kmh(distance_km, driving_h) AS mean_speed_kmh,
    aero_macro_term(distance_km, driving_h) AS aero_macro,
    aux_term(mean_ambient_c, hvac_share, duration_h) AS aux
FROM planned
ORDER BY row_index;
