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
    flagged_share    DOUBLE,
    start_lat        DOUBLE,
    start_lon        DOUBLE,
    end_lat          DOUBLE,
    end_lon          DOUBLE,
    start_alt_m      DOUBLE,
    end_alt_m        DOUBLE,
    start_alt_baro_m DOUBLE,
    end_alt_baro_m   DOUBLE,
    net_elevation_m  DOUBLE,
    elevation_source VARCHAR,
    hilliness_m      DOUBLE,
    park_h           DOUBLE,
    warmup           DOUBLE,
    warmup_heat      DOUBLE,
    warmup_cool      DOUBLE,
    regen_cap_share  DOUBLE,
    regen_cap_source VARCHAR,
    regen_cap        DOUBLE,
    heating          DOUBLE,
    cooling          DOUBLE
);

-- Columns newer than a warehouse built before them (INSERT BY NAME needs them); the next build of each
-- day fills them.
ALTER TABLE trips ADD COLUMN IF NOT EXISTS driving_h DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS flagged_share DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS start_lat DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS start_lon DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS end_lat DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS end_lon DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS start_alt_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS end_alt_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS start_alt_baro_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS end_alt_baro_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS net_elevation_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS elevation_source VARCHAR;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS hilliness_m DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS park_h DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS warmup DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS warmup_heat DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS warmup_cool DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS regen_cap_share DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS regen_cap_source VARCHAR;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS regen_cap DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS heating DOUBLE;
ALTER TABLE trips ADD COLUMN IF NOT EXISTS cooling DOUBLE;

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
COMMENT ON COLUMN trips.start_lat IS 'Mean latitude of the trip''s first endpoint_s seconds with a GPS fix (where it left), degrees WGS84';
COMMENT ON COLUMN trips.start_lon IS 'Mean longitude of the same seconds, degrees WGS84';
COMMENT ON COLUMN trips.end_lat IS 'Mean latitude of the trip''s last endpoint_s seconds with a GPS fix (where it parked), degrees WGS84';
COMMENT ON COLUMN trips.end_lon IS 'Mean longitude of the same seconds, degrees WGS84';
COMMENT ON COLUMN trips.start_alt_m IS 'Mean raw GPS altitude of the first endpoint_s seconds with a fix, m above MSL';
COMMENT ON COLUMN trips.end_alt_m IS 'Mean raw GPS altitude of the last endpoint_s seconds with a fix, m above MSL';
COMMENT ON COLUMN trips.start_alt_baro_m IS 'Mean barometric or CAN altitude (telemetry alt_baro_m) of the first endpoint_s seconds, m; NULL where no source logs it (none of the supported formats does yet)';
COMMENT ON COLUMN trips.end_alt_baro_m IS 'The same for the last endpoint_s seconds, m';
COMMENT ON COLUMN trips.net_elevation_m IS 'End minus start elevation from the best source (elevation_source): barometric, the two parking places'' averaged GPS altitude (sql/trip_places.sql), else the smoothed track (climb_m - descent_m), m';
COMMENT ON COLUMN trips.elevation_source IS 'Source of net_elevation_m: baro, places or track';
COMMENT ON COLUMN trips.hilliness_m IS 'climb_m + descent_m, m: with net_elevation_m the extended model''s elevation form';
COMMENT ON COLUMN trips.park_h IS 'Key-off to key-on: hours since the vehicle''s previous trip ended (NULL for its first trip), h';
COMMENT ON COLUMN trips.warmup IS 'Warm-up as the issue proposed it (not in the extended model: warmup_heat and warmup_cool beat it leak-free), ln(1 + park_h) * |20 - mean_ambient_c| * hvac_share (park_h 12 h when unknown), degC';
COMMENT ON COLUMN trips.warmup_heat IS 'Extended model''s heating warm-up ln(1 + park_h) * hvac_share where mean_ambient_c < 20, else 0 (park_h 12 h when unknown)';
COMMENT ON COLUMN trips.warmup_cool IS 'Extended model''s cooling pull-down ln(1 + park_h) * hvac_share where mean_ambient_c >= 20, else 0';
COMMENT ON COLUMN trips.regen_cap_share IS 'Share of the trip''s time with the BMS charge limit below regen_cap_kw (15 kW); without a logged limit 1 when soc_start_pct > 90 else 0 (regen_cap_source), 0..1';
COMMENT ON COLUMN trips.regen_cap_source IS 'What regen_cap_share comes from: charge_limit or soc (NULL: neither logged, share 0)';
COMMENT ON COLUMN trips.regen_cap IS 'Extended model''s regen-availability term kinetic * regen_cap_share, (km/h)^2';
COMMENT ON COLUMN trips.heating IS 'Heating hinge max(20 - mean_ambient_c, 0) * hvac_share * duration_h, degC*h';
COMMENT ON COLUMN trips.cooling IS 'Cooling hinge max(mean_ambient_c - 20, 0) * hvac_share * duration_h, degC*h';
