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
