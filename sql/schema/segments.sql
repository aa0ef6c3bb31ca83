-- segments: 2/5/10-minute blocks of each trip (docs/contracts.md §3, built by sql/segments.sql).
CREATE TABLE IF NOT EXISTS segments (
    trip_id          VARCHAR NOT NULL,
    vehicle_id       VARCHAR NOT NULL,
    date             DATE NOT NULL,
    segment_minutes  INTEGER NOT NULL,
    segment_index    INTEGER NOT NULL,
    start_ts         TIMESTAMPTZ NOT NULL,
    end_ts           TIMESTAMPTZ NOT NULL,
    partial          BOOLEAN NOT NULL,
    n_samples        INTEGER NOT NULL,
    duration_h       DOUBLE NOT NULL,
    distance_km      DOUBLE NOT NULL,
    aero             DOUBLE,
    aux              DOUBLE,
    kinetic          DOUBLE,
    kinetic_pos      DOUBLE,
    kinetic_neg      DOUBLE,
    climb_m          DOUBLE,
    descent_m        DOUBLE,
    cmf              DOUBLE,
    cmf_pos          DOUBLE,
    cmf_neg          DOUBLE,
    mean_ambient_c   DOUBLE,
    hvac_share       DOUBLE,
    energy_kwh       DOUBLE,
    traction_kwh     DOUBLE,
    regen_kwh        DOUBLE,
    PRIMARY KEY (trip_id, segment_minutes, segment_index)
);

COMMENT ON TABLE segments IS 'Micro-trips: each trip cut into consecutive blocks of 2, 5 and 10 minutes from its start_ts; a step (row) belongs to the block its end time falls in. The last block is kept and flagged partial, so additive columns (n_samples, duration_h, distance_km, aero, kinetic*, climb_m, descent_m, energy_kwh, traction_kwh, regen_kwh) sum to the trip''s; check sql/checks/segments_sum_to_trips.sql.';
COMMENT ON COLUMN segments.trip_id IS 'Trip the block belongs to (trips.trip_id)';
COMMENT ON COLUMN segments.vehicle_id IS 'Vehicle identifier';
COMMENT ON COLUMN segments.date IS 'Local day the trip starts on (trips.date)';
COMMENT ON COLUMN segments.segment_minutes IS 'Block length, min: 2, 5 or 10';
COMMENT ON COLUMN segments.segment_index IS 'Block number from the trip start, 0-based: covers (start + i*L, start + (i+1)*L]; a block with no rows (inside a lapse) is absent';
COMMENT ON COLUMN segments.start_ts IS 'UTC time of the row before the first step of the block (= previous block end)';
COMMENT ON COLUMN segments.end_ts IS 'UTC time of the last row of the block';
COMMENT ON COLUMN segments.partial IS 'True for the last block of a trip when it is shorter than segment_minutes';
COMMENT ON COLUMN segments.n_samples IS 'Steps (rows) in the block, count; sum over a trip = trips.n_samples - 1 (the start row carries no step)';
COMMENT ON COLUMN segments.duration_h IS 'Sum of the block''s time steps, h';
COMMENT ON COLUMN segments.distance_km IS 'Sum of step distances, km';
COMMENT ON COLUMN segments.aero IS 'Sum v_i^2 * ds_i, (km/h)^2*km';
COMMENT ON COLUMN segments.aux IS '|20 - mean_ambient_c| * hvac_share * duration_h of the block, degC*h (not additive)';
COMMENT ON COLUMN segments.kinetic IS 'Sum |v_i^2 - v_(i-1)^2|, (km/h)^2';
COMMENT ON COLUMN segments.kinetic_pos IS 'Sum of positive steps of v^2 (CMF+ * distance), (km/h)^2';
COMMENT ON COLUMN segments.kinetic_neg IS 'Sum of magnitudes of negative steps of v^2 (CMF- * distance), (km/h)^2';
COMMENT ON COLUMN segments.climb_m IS 'Sum of positive smoothed-altitude steps, m';
COMMENT ON COLUMN segments.descent_m IS 'Sum of magnitudes of negative smoothed-altitude steps, m';
COMMENT ON COLUMN segments.cmf IS 'kinetic / distance, (m/s)^2/m; NULL when the block has no distance';
COMMENT ON COLUMN segments.cmf_pos IS 'CMF+ = kinetic_pos / distance, (m/s)^2/m';
COMMENT ON COLUMN segments.cmf_neg IS 'CMF- = kinetic_neg / distance, (m/s)^2/m';
COMMENT ON COLUMN segments.mean_ambient_c IS 'Time-weighted mean ambient temperature, degC';
COMMENT ON COLUMN segments.hvac_share IS 'Share of block time with the climate on, 0..1';
COMMENT ON COLUMN segments.energy_kwh IS 'Net battery energy, kWh, + = discharge';
COMMENT ON COLUMN segments.traction_kwh IS 'Positive part of battery energy, kWh';
COMMENT ON COLUMN segments.regen_kwh IS 'Magnitude of the negative part (regeneration), kWh';
