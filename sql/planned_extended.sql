-- The extended model's inputs of a planned trip (ev-energy predict --model extended): the trace's trip
-- row (`planned`, by sql/trips.sql) with what a trace cannot hold, given by the user, put in by the
-- macros of sql/regressors.sql that sql/trips.sql and sql/trip_places.sql use:
--   $park_h           hours the car stood before the trip (its warm-up; no previous trip in a trace)
--   $soc_start_pct    state of charge at departure (regen availability; a trace logs no charge limit)
--   $net_elevation_m  end minus start elevation, m (a map or DEM); NULL keeps the trace's track
--   $regen_cap_share  share of the trip with regen capped, 0..1, where known (Python API: a recorded
--                     trip's own); NULL: from $soc_start_pct
SELECT
    * REPLACE (
        CAST($park_h AS DOUBLE) AS park_h,
        warmup_term($park_h, mean_ambient_c, hvac_share) AS warmup,
        warmup_heat_term($park_h, mean_ambient_c, hvac_share) AS warmup_heat,
        warmup_cool_term($park_h, mean_ambient_c, hvac_share) AS warmup_cool,
        coalesce(CAST($regen_cap_share AS DOUBLE), regen_cap_share(NULL, $soc_start_pct)) AS regen_cap_share,
        CASE WHEN $regen_cap_share IS NULL THEN 'soc' ELSE 'given' END AS regen_cap_source,
        kinetic * coalesce(CAST($regen_cap_share AS DOUBLE), regen_cap_share(NULL, $soc_start_pct)) AS regen_cap,
        CAST($soc_start_pct AS DOUBLE) AS soc_start_pct,
        coalesce(CAST($net_elevation_m AS DOUBLE), net_elevation_m) AS net_elevation_m,
        CASE WHEN $net_elevation_m IS NULL THEN elevation_source ELSE 'given' END AS elevation_source
    )
FROM planned;
