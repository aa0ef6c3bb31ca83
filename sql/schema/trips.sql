-- trips: one row per detected trip (docs/contracts.md §3, rule in sql/trips.sql and docs/warehouse.md).
-- Idempotent: run by Warehouse.connect() on every open.
CREATE TABLE IF NOT EXISTS trips (
    trip_id          VARCHAR PRIMARY KEY,
    vehicle_id       VARCHAR NOT NULL,
    date             DATE NOT NULL,
    start_ts         TIMESTAMPTZ NOT NULL,
    end_ts           TIMESTAMPTZ NOT NULL,
    n_samples        INTEGER NOT NULL,
    duration_h       DOUBLE NOT NULL,
    driving_h        DOUBLE,
    distance_km      DOUBLE NOT NULL,
    mean_speed_kmh   DOUBLE,
    aero_macro       DOUBLE,
    aero             DOUBLE,
    aux              DOUBLE,
    kinetic          DOUBLE,
    kinetic_pos      DOUBLE,
    kinetic_neg      DOUBLE,
    climb_m          DOUBLE,
    descent_m        DOUBLE,
    cmf              DOUBLE,
    mean_ambient_c   DOUBLE,
    hvac_share       DOUBLE,
    energy_kwh       DOUBLE,
    traction_kwh     DOUBLE,
    regen_kwh        DOUBLE,
    regen_share      DOUBLE,
    soc_start_pct    DOUBLE,
    soc_end_pct      DOUBLE,
    speed_source     VARCHAR,
    lapse_count      INTEGER,
    longest_lapse_s  DOUBLE,
    gps_loss_s       INTEGER,
    position_jumps   INTEGER,
    speed_spikes     INTEGER,
    dropped_frames   INTEGER,
    flagged_share    DOUBLE
);

-- Columns newer than a warehouse built before them (INSERT BY NAME needs them); the next build of each
-- day fills them.
ALTER TABLE trips ADD COLUMN IF NOT EXISTS driving_h DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS flagged_share DOUBLE;

COMMENT ON TABLE trips IS 'One row per detected trip: the time the car is on (moving, climate on, or drawing more than standby) around its moving seconds (CAN speed > 0.1 km/h, GPS speed > 2 km/h), split by standstills >= 15 min, logger gaps > 10 min, charging and source_trip changes; a source cut into trips by its publisher (source_trip) gives one trip per source trip (rule: sql/trips.sql, docs/warehouse.md; thresholds: pipelines.warehouse.TripRules). Steps are summed over the rows after start_ts up to end_ts. Rebuilt per vehicle-day (delete+insert); trip_id is stable across reruns.';
COMMENT ON COLUMN trips.trip_id IS 'Key: <vehicle_id>:<start_ts in UTC as YYYYMMDDTHHMMSSZ>; stable across reruns (notes in trip_notes survive)';
COMMENT ON COLUMN trips.vehicle_id IS 'Vehicle identifier (lake partition vehicle=)';
COMMENT ON COLUMN trips.date IS 'Local calendar day (vehicle time zone) the trip starts on; the build partition';
COMMENT ON COLUMN trips.start_ts IS 'UTC timestamp of the first row of the trip (car on before its first moving second)';
COMMENT ON COLUMN trips.end_ts IS 'UTC timestamp of the last row of the trip (car still on after its last moving second)';
COMMENT ON COLUMN trips.n_samples IS '1 Hz telemetry rows from start_ts to end_ts inclusive (count)';
COMMENT ON COLUMN trips.duration_h IS 'end_ts - start_ts, h (the whole time on: idle before leaving and after arriving, stops inside the trip); the aux term uses it';
COMMENT ON COLUMN trips.distance_km IS 'Sum of step distances, km';
COMMENT ON COLUMN trips.driving_h IS 'First to last moving second, h (the paper''s trip time; mean_speed_kmh and aero_macro use it)';
COMMENT ON COLUMN trips.mean_speed_kmh IS 'distance_km / driving_h, km/h';
COMMENT ON COLUMN trips.aero_macro IS 'Macro aero regressor <v>^2 * distance with <v> the trip mean speed, (km/h)^2*km';
COMMENT ON COLUMN trips.aero IS 'Hybrid aero regressor sum v_i^2 * ds_i, (km/h)^2*km';
COMMENT ON COLUMN trips.aux IS 'Auxiliary regressor |20 - mean_ambient_c| * hvac_share * duration_h, degC*h';
COMMENT ON COLUMN trips.kinetic IS 'Sum |v_i^2 - v_(i-1)^2| (= CMF * distance), (km/h)^2';
COMMENT ON COLUMN trips.kinetic_pos IS 'Sum of the positive steps of v^2, (km/h)^2';
COMMENT ON COLUMN trips.kinetic_neg IS 'Sum of the magnitudes of the negative steps of v^2, (km/h)^2';
COMMENT ON COLUMN trips.climb_m IS 'Sum of positive steps of smoothed altitude, m (>= 0)';
COMMENT ON COLUMN trips.descent_m IS 'Sum of magnitudes of negative steps of smoothed altitude, m (>= 0)';
COMMENT ON COLUMN trips.cmf IS 'Constant motion factor kinetic / distance, (m/s)^2/m (= (km/h)^2/km / 12960)';
COMMENT ON COLUMN trips.mean_ambient_c IS 'Time-weighted mean ambient temperature, degC';
COMMENT ON COLUMN trips.hvac_share IS 'Share of the trip time with the climate on, 0..1';
COMMENT ON COLUMN trips.energy_kwh IS 'Net battery energy, trapezoid of V*I over real time steps, kWh, + = drawn from the battery';
COMMENT ON COLUMN trips.traction_kwh IS 'Integral of the positive part of battery power, kWh';
COMMENT ON COLUMN trips.regen_kwh IS 'Magnitude of the integral of the negative part of battery power (regeneration), kWh';
COMMENT ON COLUMN trips.regen_share IS 'regen_kwh / traction_kwh, ratio';
COMMENT ON COLUMN trips.soc_start_pct IS 'State of charge at start_ts, %';
COMMENT ON COLUMN trips.soc_end_pct IS 'State of charge at end_ts, %';
COMMENT ON COLUMN trips.speed_source IS 'Speed the regressors use: can or gps (most frequent in the trip)';
COMMENT ON COLUMN trips.lapse_count IS 'Steps inside the trip flagged is_lapse (gap > 3 s at 1 Hz), count';
COMMENT ON COLUMN trips.longest_lapse_s IS 'Longest time step inside the trip, s';
COMMENT ON COLUMN trips.gps_loss_s IS 'Seconds (rows) inside the trip without a valid GPS fix, s';
COMMENT ON COLUMN trips.position_jumps IS 'Rows flagged position_jump inside the trip, count';
COMMENT ON COLUMN trips.speed_spikes IS 'Rows flagged speed_spike inside the trip, count';
COMMENT ON COLUMN trips.dropped_frames IS 'Estimated frames missing: sum over rows of (trip median n_frames - n_frames) where a second holds < 90 % of the median, count';
COMMENT ON COLUMN trips.flagged_share IS 'Share of the trip''s rows (seconds) with any telemetry quality flag (quality_flags <> 0: a value nulled as impossible, a GPS jump or spike; docs/contracts.md section 2), ratio';
