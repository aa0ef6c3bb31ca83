-- segments_staging: the 2/5/10-minute blocks (micro-trips) of the trips of the requested days,
-- from telemetry_steps (sql/telemetry_steps.sql) and the pass's trips, trips_staging (sql/trips.sql;
-- sql/trip_places.sql changes none of the columns read here).
--
-- Block i of length L covers (start_ts + i*L, start_ts + (i+1)*L]; a step belongs to the block in
-- which its row (the step's end) falls. Every step of the trip (start_ts < ts <= end_ts) falls in
-- exactly one block, so distance, time, energy, aero, kinetic terms, climb and descent of a trip's
-- blocks add up to the trip's. The last block is kept and flagged partial when it is shorter than L.
-- A block holding no row (entirely inside a lapse) does not exist; the lapse step that closes it is
-- counted in the next block, which therefore starts at the previous row.
--
-- Parameters: $vehicle_id, $days DATE[], $segment_minutes INTEGER[].
-- Needs the formula macros of sql/regressors.sql (pipelines.warehouse.runner.install_macros).
CREATE OR REPLACE TEMP TABLE segments_staging AS
WITH day_trips AS (
    SELECT trip_id, vehicle_id, date, start_ts, end_ts
    FROM trips_staging
    WHERE vehicle_id = $vehicle_id
      AND date IN (SELECT unnest($days::DATE[]))
),
step_rows AS (
    SELECT s.*, t.trip_id, t.vehicle_id, t.date, t.start_ts AS trip_start_ts, t.end_ts AS trip_end_ts
    FROM telemetry_steps AS s
    ASOF JOIN day_trips AS t ON s.ts >= t.start_ts
    WHERE s.ts > t.start_ts AND s.ts <= t.end_ts
),
lengths AS (
    SELECT unnest($segment_minutes::INTEGER[]) AS segment_minutes
),
blocked AS (
    SELECT
        r.*,
        l.segment_minutes,
        CAST(ceil(epoch(r.ts - r.trip_start_ts) / (l.segment_minutes * 60)) AS INTEGER) - 1 AS segment_index
    FROM step_rows AS r
    CROSS JOIN lengths AS l
),
ordered AS (
    -- Every sum below must add its block's steps in time order: unordered, the first block of a
    -- pass's trip got other last bits when the pass held more days (the aggregate took the rows in
    -- another order), and a range is built in batches of days (pipelines/warehouse/build.py). The
    -- rows leave this window sorted by block and time, and on one thread (single_threaded) each
    -- plain sum adds them in that order, as sql/trips.sql's do: the bits of sum(x ORDER BY ts),
    -- without its sort per aggregate (fourteen of them were most of the statement).
    SELECT *, row_number() OVER (PARTITION BY trip_id, segment_minutes, segment_index ORDER BY ts) AS step_no
    FROM blocked
),
agg AS (
    SELECT
        trip_id,
        any_value(vehicle_id) AS vehicle_id,
        any_value(date) AS date,
        segment_minutes,
        segment_index,
        min(prev_ts) AS start_ts,
        max(ts) AS end_ts,
        -- Nominal end of the block past the trip's end: the block was cut short.
        any_value(trip_start_ts) + to_seconds((segment_index + 1) * segment_minutes * 60)
            > any_value(trip_end_ts) AS partial,
        max(step_no) AS n_samples,
        sum(dt_s) / 3600 AS duration_h,
        coalesce(sum(d_km), 0) AS distance_km,
        coalesce(sum(aero_step), 0) AS aero,
        coalesce(sum(abs(dv2)), 0) AS kinetic,
        coalesce(sum(greatest(dv2, 0)), 0) AS kinetic_pos,
        coalesce(sum(greatest(-dv2, 0)), 0) AS kinetic_neg,
        coalesce(sum(climb_step), 0) AS climb_m,
        coalesce(sum(descent_step), 0) AS descent_m,
        sum(ambient_c * dt_s) FILTER (WHERE ambient_c IS NOT NULL)
            / sum(dt_s) FILTER (WHERE ambient_c IS NOT NULL) AS mean_ambient_c,
        coalesce(sum(dt_s) FILTER (WHERE hvac_on), 0)
            / sum(dt_s) FILTER (WHERE hvac_on IS NOT NULL) AS hvac_share,
        coalesce(sum(e_kwh), 0) AS energy_kwh,
        coalesce(sum(pos_kwh), 0) AS traction_kwh,
        coalesce(sum(neg_kwh), 0) AS regen_kwh
    FROM ordered
    GROUP BY trip_id, segment_minutes, segment_index
)
SELECT
    trip_id,
    vehicle_id,
    date,
    segment_minutes,
    segment_index,
    start_ts,
    end_ts,
    partial,
    CAST(n_samples AS INTEGER) AS n_samples,
    duration_h,
    distance_km,
    aero,
    aux_term(mean_ambient_c, hvac_share, duration_h) AS aux,
    kinetic,
    kinetic_pos,
    kinetic_neg,
    climb_m,
    descent_m,
    cmf_term(kinetic, distance_km) AS cmf,
    cmf_term(kinetic_pos, distance_km) AS cmf_pos,
    cmf_term(kinetic_neg, distance_km) AS cmf_neg,
    mean_ambient_c,
    hvac_share,
    energy_kwh,
    traction_kwh,
    regen_kwh
FROM agg
ORDER BY trip_id, segment_minutes, segment_index;
