-- The regressor formulas that are not plain sums of steps, each written once (De Cauwer et al. 2015).
-- sql/trips.sql and sql/segments.sql call them; ev-energy predict evaluates them on planned trips
-- (sql/planned_trips.sql), so a planned trip gets exactly the warehouse's values.
-- Installed as TEMP macros on every connection that runs those files:
-- pipelines.warehouse.runner.install_macros (Warehouse.connect, the trace and planned-trip paths).
-- TEMP: nothing is stored in the warehouse file, so the published copy stays plain tables.

-- Comfort temperature of the auxiliary term: the climate works against |comfort - ambient|, degC.
CREATE OR REPLACE TEMP MACRO comfort_c() AS CAST(20 AS DOUBLE);

-- Mean speed of a trip, km/h (duration includes the stops inside it).
CREATE OR REPLACE TEMP MACRO mean_speed_kmh(distance_km, duration_h) AS distance_km / duration_h;

-- Macro model's aerodynamic term <v>^2 * distance (Eq. 3), (km/h)^2*km.
CREATE OR REPLACE TEMP MACRO aero_macro_term(distance_km, duration_h) AS
    (distance_km / duration_h) ^ 2 * distance_km;

-- Auxiliary term |comfort - T| * hvac_share * duration (Eq. 3), degC*h.
CREATE OR REPLACE TEMP MACRO aux_term(ambient_c, hvac_share, duration_h) AS
    abs(comfort_c() - ambient_c) * hvac_share * duration_h;

-- Constant motion factor: a kinetic sum per distance, (km/h)^2/km -> (m/s)^2/m (1 / 3.6^2 / 1000);
-- NULL for a zero distance.
CREATE OR REPLACE TEMP MACRO cmf_term(kinetic, distance_km) AS kinetic / nullif(distance_km, 0) / 12960;

-- Extended model (docs/models.md, "The extended model"): terms beyond the paper's, each written once.

-- Heating and cooling as separate hinges: the climate works on max(comfort - T, 0) or max(T - comfort, 0),
-- and a heat pump or PTC heater costs differently per degree than the compressor, degC*h.
CREATE OR REPLACE TEMP MACRO heating_term(ambient_c, hvac_share, duration_h) AS
    greatest(comfort_c() - ambient_c, 0) * hvac_share * duration_h;
CREATE OR REPLACE TEMP MACRO cooling_term(ambient_c, hvac_share, duration_h) AS
    greatest(ambient_c - comfort_c(), 0) * hvac_share * duration_h;

-- A parked car soaks toward ambient: the cabin and pack the climate warms (or cools) first cost more
-- the longer it stood. log1p: the first hours count most, a week is not 40 times a night. A trip
-- with no known previous key-off (the vehicle's first) counts as a night's park.
CREATE OR REPLACE TEMP MACRO unknown_park_h() AS CAST(12 AS DOUBLE);
CREATE OR REPLACE TEMP MACRO soak_term(park_h) AS ln(1 + coalesce(park_h, unknown_park_h()));
CREATE OR REPLACE TEMP MACRO warmup_term(park_h, ambient_c, hvac_share) AS
    soak_term(park_h) * abs(comfort_c() - ambient_c) * hvac_share;
-- The same soak without the temperature difference, heating and cooling apart: a heater's (or the
-- A/C's) warm-up transient runs near its power limit for a time the soak sets, so its energy follows
-- the soak more than the degrees; leak-free it beat warmup_term (docs/models.md, the evidence).
CREATE OR REPLACE TEMP MACRO warmup_heat_term(park_h, ambient_c, hvac_share) AS
    soak_term(park_h) * hvac_share * CASE WHEN ambient_c < comfort_c() THEN 1.0 ELSE 0.0 END;
CREATE OR REPLACE TEMP MACRO warmup_cool_term(park_h, ambient_c, hvac_share) AS
    soak_term(park_h) * hvac_share * CASE WHEN ambient_c >= comfort_c() THEN 1.0 ELSE 0.0 END;

-- Regeneration availability, 0..1: the share of the trip's time the BMS charge limit capped it; where
-- no limit is logged, whether the trip left with a nearly full pack (SOC above 90 %), which is when
-- a BMS caps regeneration; 0 where neither is known (nothing says it was capped).
CREATE OR REPLACE TEMP MACRO regen_cap_share(charge_cap_share, soc_start_pct) AS
    coalesce(charge_cap_share, CASE WHEN soc_start_pct > 90 THEN 1.0 ELSE 0.0 END);

-- The elevation form: net elevation (end - start) and hilliness (climb + descent) span the same
-- space as climb and descent, and the net coefficient is the net slope (B_climb - B_descent) / 2.
CREATE OR REPLACE TEMP MACRO hilliness_term(climb_m, descent_m) AS climb_m + descent_m;

-- Net elevation from the best source (docs/models.md, "Altitude sources", measured on the simulator
-- against its truth): barometric (or CAN) altitude at both ends; else the two parking places' averaged
-- GPS altitude where each has at least dem_place_visits() visits; else a user-supplied DEM at both ends
-- (EV_ENERGY_DEM, pipelines/dem.py); else the places of fewer visits; else the smoothed track
-- (climb - descent). place_visits: the fewer visits of the two places (NULL: none known).
-- Why 20 visits: one visit's GPS altitude is off by 5-20 m (the simulator's receivers; real ones
-- alike), so a place's mean beats a 1" DEM's few metres from about (12 m / 3 m)^2 = 16 visits on;
-- measured, places of 30+ visits 0.8-1.2 m RMSE against the DEM's 2-6 m, of under 10 visits
-- 5-7 m against 3-5 m.
CREATE OR REPLACE TEMP MACRO dem_place_visits() AS 20;
CREATE OR REPLACE TEMP MACRO net_elevation(start_baro, end_baro, start_place, end_place, place_visits,
                                           start_dem, end_dem, climb_m, descent_m) AS
    CASE
        WHEN start_baro IS NOT NULL AND end_baro IS NOT NULL THEN end_baro - start_baro
        WHEN start_place IS NOT NULL AND end_place IS NOT NULL AND place_visits >= dem_place_visits()
            THEN end_place - start_place
        WHEN start_dem IS NOT NULL AND end_dem IS NOT NULL THEN end_dem - start_dem
        WHEN start_place IS NOT NULL AND end_place IS NOT NULL THEN end_place - start_place
        ELSE climb_m - descent_m
    END;
CREATE OR REPLACE TEMP MACRO elevation_source(start_baro, end_baro, start_place, end_place, place_visits,
                                              start_dem, end_dem) AS
    CASE
        WHEN start_baro IS NOT NULL AND end_baro IS NOT NULL THEN 'baro'
        WHEN start_place IS NOT NULL AND end_place IS NOT NULL AND place_visits >= dem_place_visits()
            THEN 'places'
        WHEN start_dem IS NOT NULL AND end_dem IS NOT NULL THEN 'dem'
        WHEN start_place IS NOT NULL AND end_place IS NOT NULL THEN 'places'
        ELSE 'track'
    END;
