-- trip_places: the extended model's trip inputs that need a vehicle's other trips, filled in `trips`
-- after every build of that vehicle (pipelines.warehouse.build.build_trips_range). A rerun computes
-- the same values from the same trips: it replaces, never adds.
--
--   * park_h: key-off to key-on, the hours from the vehicle's previous trip's end_ts to this trip's
--     start_ts (NULL for its first trip); warmup, warmup_heat and warmup_cool from it (the
--     macros of sql/regressors.sql).
--   * Parking places: every trip start and end is a visit to the grid cell ($place_m square, in
--     metres from the equator and the cell row's meridian spacing) of its position (trips.start_lat
--     ..., the means of its first/last $endpoint_s seconds). A place's altitude is the mean of its
--     visits' raw GPS altitudes: GPS vertical error is several metres per fix and mostly independent
--     between visits days apart, so a place visited a hundred times is known to a metre or two,
--     where the smoothed track's net elevation carries the whole error of two single fixes.
--   * DEM heights at the trip's ends: temp table trip_dem_ends (trip_id, start_dem_m, end_dem_m),
--     staged by pipelines.dem.stage_dem_ends from EV_ENERGY_DEM just before (empty without a DEM).
--   * net_elevation_m from the best source (the macros net_elevation / elevation_source): barometric
--     altitude at both ends (the trip's own, without GPS error); else both places known from
--     dem_place_visits() visits or more; else the DEM; else both places with at least
--     $min_place_visits visits; else the smoothed track's climb_m - descent_m. elevation_source says
--     which: baro, places, dem or track.
--
-- Parameters: $vehicle_id, $place_m, $min_place_visits.
-- Needs the formula macros of sql/regressors.sql and the temp table trip_dem_ends.
UPDATE trips
SET
    park_h = p.park_h,
    warmup = warmup_term(p.park_h, trips.mean_ambient_c, trips.hvac_share),
    warmup_heat = warmup_heat_term(p.park_h, trips.mean_ambient_c, trips.hvac_share),
    warmup_cool = warmup_cool_term(p.park_h, trips.mean_ambient_c, trips.hvac_share),
    net_elevation_m = net_elevation(
        trips.start_alt_baro_m, trips.end_alt_baro_m, p.start_place_alt, p.end_place_alt, p.place_visits,
        p.start_dem_m, p.end_dem_m, trips.climb_m, trips.descent_m),
    elevation_source = elevation_source(
        trips.start_alt_baro_m, trips.end_alt_baro_m, p.start_place_alt, p.end_place_alt, p.place_visits,
        p.start_dem_m, p.end_dem_m)
FROM (
    WITH own AS (
        SELECT trip_id, start_ts, end_ts, start_lat, start_lon, start_alt_m, end_lat, end_lon, end_alt_m
        FROM trips
        WHERE vehicle_id = $vehicle_id
    ),
    visits AS (
        SELECT trip_id, 'start' AS side, start_lat AS lat, start_lon AS lon, start_alt_m AS alt_m FROM own
        UNION ALL
        SELECT trip_id, 'end' AS side, end_lat AS lat, end_lon AS lon, end_alt_m AS alt_m FROM own
    ),
    cells AS (
        SELECT
            trip_id,
            side,
            alt_m,
            CAST(floor(lat * 111320.0 / $place_m) AS BIGINT) AS cell_y,
            -- The cell row's own meridian spacing, so a place's cell does not depend on which visit
            -- is looked at.
            CAST(floor(lon * 111320.0 * cos(radians((floor(lat * 111320.0 / $place_m) + 0.5) * $place_m / 111320.0))
                       / $place_m) AS BIGINT) AS cell_x
        FROM visits
        WHERE lat IS NOT NULL AND lon IS NOT NULL
    ),
    places AS (
        SELECT cell_y, cell_x, avg(alt_m) AS alt_m, count(alt_m) AS n_visits
        FROM cells
        GROUP BY cell_y, cell_x
    ),
    ends AS (
        SELECT
            c.trip_id,
            c.side,
            CASE WHEN pl.n_visits >= $min_place_visits THEN pl.alt_m END AS place_alt,
            pl.n_visits
        FROM cells AS c
        JOIN places AS pl USING (cell_y, cell_x)
    )
    SELECT
        o.trip_id,
        epoch(o.start_ts - lag(o.end_ts) OVER (ORDER BY o.start_ts)) / 3600 AS park_h,
        s.place_alt AS start_place_alt,
        e.place_alt AS end_place_alt,
        least(s.n_visits, e.n_visits) AS place_visits,
        d.start_dem_m,
        d.end_dem_m
    FROM own AS o
    LEFT JOIN ends AS s ON s.trip_id = o.trip_id AND s.side = 'start'
    LEFT JOIN ends AS e ON e.trip_id = o.trip_id AND e.side = 'end'
    LEFT JOIN trip_dem_ends AS d ON d.trip_id = o.trip_id
) AS p
WHERE trips.trip_id = p.trip_id;
