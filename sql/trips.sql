-- trips_staging: trips detected in telemetry_steps (sql/telemetry_steps.sql), kept when they start on
-- one of the requested local days. Columns as the trips table (sql/schema/trips.sql).
--
-- The rule (also in docs/warehouse.md):
--   * A second is moving when speed_kmh > $moving_kmh (CAN speed; > $moving_gps_kmh where the speed
--     comes from GPS, whose noise moves a parked car) and the car is not charging.
--   * Consecutive moving seconds belong to the same trip unless, between them, (a) more than
--     $standstill_s seconds pass (a standstill of >= $standstill_s s with no movement: parked; not
--     inside a publisher's trip),
--     (b) a time step longer than $gap_s lies (logger gap), (c) a row is charging, or
--     (d) source_trip changes (sources already cut into trips).
--   * A source cut into trips by its publisher (source_trip set, e.g. TUM: one file = one trip):
--     the trip spans its source_trip's rows (within one break group), whatever its standstills.
--   * Otherwise the trip spans the time the car is on around its moving seconds: from the earliest
--     car-on row (telemetry_steps.car_on: moving, climate on, |power| >= $on_power_kw or |current|
--     >= $on_current_a; never charging) of the unbroken on-run before its first moving second to the
--     latest one after its last, each side less than $standstill_s long, never into the previous
--     trip's moving part or past the next trip's first row. Idle with the climate on before leaving
--     and after arriving belongs to the trip; an off row, charging or a gap ends it.
--   * duration_h is the whole span (the climate runs in the idle seconds: aux uses it, and segments
--     add up to it); mean_speed_kmh and aero_macro use the driving time, first to last moving second,
--     the paper's definitions (idle seconds add nothing to distance, aero or kinetic terms).
--   * Kept only with distance > $min_distance_km and more than $min_moving_s moving seconds.
--   * The first row contributes no step: its step (distance, energy, ...) belongs to the time before
--     the trip. Steps of rows start_ts < ts <= end_ts are summed.
--   * date = local calendar day of start_ts in $timezone; the caller passes the neighbouring days'
--     telemetry so trips across midnight stay whole and a trip already running at midnight is not
--     cut into a second one.
--
-- Parameters: $vehicle_id, $timezone, $days DATE[] ($moving_kmh, $moving_gps_kmh, $gap_s,
--   $on_power_kw and $on_current_a are applied in telemetry_steps),
--   $standstill_s, $min_distance_km, $min_moving_s, $frame_shortfall (share of the trip's median
--   frames per second below which a second counts as having dropped frames).
-- Needs the formula macros of sql/regressors.sql (pipelines.warehouse.runner.install_macros).
CREATE OR REPLACE TEMP TABLE trips_staging AS
WITH moving AS (
    SELECT
        ts,
        source_trip,
        break_count,
        lag(ts) OVER w AS prev_moving_ts,
        lag(break_count) OVER w AS prev_break_count
    FROM telemetry_steps
    WHERE moving
    WINDOW w AS (ORDER BY ts)
),
numbered AS (
    SELECT
        ts,
        source_trip,
        sum(CASE
                WHEN prev_moving_ts IS NULL
                  OR (epoch(ts - prev_moving_ts) > $standstill_s AND source_trip IS NULL)
                  OR break_count <> prev_break_count THEN 1
                ELSE 0
            END) OVER (ORDER BY ts ROWS UNBOUNDED PRECEDING) AS seq
    FROM moving
),
cores AS (
    -- The moving part of each candidate: first to last moving second.
    SELECT seq, min(ts) AS move_start_ts, max(ts) AS move_end_ts, count(*) AS moving_s,
           any_value(source_trip) AS source_trip
    FROM numbered
    GROUP BY seq
),
core_runs AS (
    -- The on-run and break group at each end of the core, and the neighbouring cores' ends.
    SELECT
        c.*,
        a.on_run AS start_run, a.break_count AS start_break,
        b.on_run AS end_run, b.break_count AS end_break,
        lag(c.move_end_ts) OVER (ORDER BY c.move_start_ts) AS prev_move_end_ts,
        lead(c.move_start_ts) OVER (ORDER BY c.move_start_ts) AS next_move_start_ts
    FROM cores AS c
    JOIN telemetry_steps AS a ON a.ts = c.move_start_ts
    JOIN telemetry_steps AS b ON b.ts = c.move_end_ts
),
heads AS (
    -- Idle before leaving: the earliest car-on row of the same on-run, less than $standstill_s
    -- before the first moving second and after the previous core; a publisher's trip: its first row.
    SELECT c.seq, min(s.ts) AS start_ts
    FROM core_runs AS c
    JOIN telemetry_steps AS s
      ON s.ts <= c.move_start_ts
     AND s.break_count = c.start_break
     AND s.ts > coalesce(c.prev_move_end_ts, '-infinity'::TIMESTAMPTZ)
     AND (CASE
              WHEN c.source_trip IS NOT NULL THEN s.source_trip = c.source_trip
              ELSE s.car_on AND s.on_run = c.start_run
                   AND epoch(c.move_start_ts - s.ts) < $standstill_s
          END)
    GROUP BY c.seq
),
spans AS (
    -- Idle after arriving, the same way forward, ending before the next trip's first row.
    SELECT c.*, h.start_ts, max(s.ts) AS end_ts
    FROM core_runs AS c
    JOIN heads AS h USING (seq)
    LEFT JOIN heads AS nh ON nh.seq = c.seq + 1
    JOIN telemetry_steps AS s
      ON s.ts >= c.move_end_ts
     AND s.break_count = c.end_break
     AND s.ts < coalesce(nh.start_ts, 'infinity'::TIMESTAMPTZ)
     AND (CASE
              WHEN c.source_trip IS NOT NULL THEN s.source_trip = c.source_trip
              ELSE s.car_on AND s.on_run = c.end_run
                   AND epoch(s.ts - c.move_end_ts) < $standstill_s
          END)
    GROUP BY ALL
),
spans_kept AS (
    -- Only candidates that can start on a requested day; the rest only served as context.
    SELECT *
    FROM spans
    WHERE CAST(start_ts AT TIME ZONE $timezone AS DATE) IN (SELECT unnest($days::DATE[]))
      AND moving_s > $min_moving_s
),
trip_rows AS (
    -- Every row from a trip's first to its last row: the latest start at or before the row (as-of
    -- join), while the row is not past that trip's end.
    SELECT
        s.*,
        sp.seq, sp.start_ts, sp.end_ts, sp.move_start_ts, sp.move_end_ts, sp.moving_s,
        s.ts > sp.start_ts AS is_step,
        -- Ordered by ts over the whole trip: the rows leave the window in time order, so the sums
        -- below add them in one order whatever else the pass held (unordered, rows of one trip came
        -- out in an order that changed with the pass's other trips, and so did their last bits).
        median(s.n_frames) OVER (
            PARTITION BY sp.seq ORDER BY s.ts ROWS BETWEEN UNBOUNDED PRECEDING AND UNBOUNDED FOLLOWING
        ) AS nominal_frames
    FROM telemetry_steps AS s
    ASOF JOIN spans_kept AS sp ON s.ts >= sp.start_ts
    WHERE s.ts <= sp.end_ts
),
agg AS (
    SELECT
        seq,
        any_value(start_ts) AS start_ts,
        any_value(end_ts) AS end_ts,
        count(*) AS n_samples,
        epoch(any_value(end_ts) - any_value(start_ts)) / 3600 AS duration_h,
        epoch(any_value(move_end_ts) - any_value(move_start_ts)) / 3600 AS driving_h,
        coalesce(sum(d_km) FILTER (WHERE is_step), 0) AS distance_km,
        coalesce(sum(aero_step) FILTER (WHERE is_step), 0) AS aero,
        coalesce(sum(abs(dv2)) FILTER (WHERE is_step), 0) AS kinetic,
        coalesce(sum(greatest(dv2, 0)) FILTER (WHERE is_step), 0) AS kinetic_pos,
        coalesce(sum(greatest(-dv2, 0)) FILTER (WHERE is_step), 0) AS kinetic_neg,
        coalesce(sum(climb_step) FILTER (WHERE is_step), 0) AS climb_m,
        coalesce(sum(descent_step) FILTER (WHERE is_step), 0) AS descent_m,
        sum(ambient_c * dt_s) FILTER (WHERE is_step AND ambient_c IS NOT NULL)
            / sum(dt_s) FILTER (WHERE is_step AND ambient_c IS NOT NULL) AS mean_ambient_c,
        coalesce(sum(dt_s) FILTER (WHERE is_step AND hvac_on), 0)
            / sum(dt_s) FILTER (WHERE is_step AND hvac_on IS NOT NULL) AS hvac_share,
        coalesce(sum(e_kwh) FILTER (WHERE is_step), 0) AS energy_kwh,
        coalesce(sum(pos_kwh) FILTER (WHERE is_step), 0) AS traction_kwh,
        coalesce(sum(neg_kwh) FILTER (WHERE is_step), 0) AS regen_kwh,
        arg_min(soc_pct, ts) FILTER (WHERE soc_pct IS NOT NULL) AS soc_start_pct,
        arg_max(soc_pct, ts) FILTER (WHERE soc_pct IS NOT NULL) AS soc_end_pct,
        mode(speed_source) AS speed_source,
        count(*) FILTER (WHERE is_step AND lapse_step) AS lapse_count,
        coalesce(max(dt_s) FILTER (WHERE is_step), 0) AS longest_lapse_s,
        count(*) FILTER (WHERE is_step AND NOT coalesce(gps_fix, false)) AS gps_loss_s,
        count(*) FILTER (WHERE is_step AND position_jump) AS position_jumps,
        count(*) FILTER (WHERE is_step AND speed_spike) AS speed_spikes,
        coalesce(sum(nominal_frames - n_frames)
            FILTER (WHERE n_frames < $frame_shortfall * nominal_frames), 0) AS dropped_frames,
        avg(CASE WHEN coalesce(quality_flags, 0) <> 0 THEN 1.0 ELSE 0.0 END) AS flagged_share,
        -- The places the trip leaves and reaches: means over its first and last $endpoint_s seconds,
        -- when the car stands there (raw GPS: the smoothing along distance does nothing at rest).
        avg(lat) FILTER (WHERE at_start AND gps_fix) AS start_lat,
        avg(lon) FILTER (WHERE at_start AND gps_fix) AS start_lon,
        avg(alt_m) FILTER (WHERE at_start AND gps_fix) AS start_alt_m,
        avg(lat) FILTER (WHERE at_end AND gps_fix) AS end_lat,
        avg(lon) FILTER (WHERE at_end AND gps_fix) AS end_lon,
        avg(alt_m) FILTER (WHERE at_end AND gps_fix) AS end_alt_m,
        avg(alt_baro_m) FILTER (WHERE at_start) AS start_alt_baro_m,
        avg(alt_baro_m) FILTER (WHERE at_end) AS end_alt_baro_m,
        -- Share of the trip's time the BMS capped regeneration (charge limit below $regen_cap_kw):
        -- near a full pack the brakes take what the motor may not give back.
        coalesce(sum(dt_s) FILTER (WHERE is_step AND charge_limit_kw < $regen_cap_kw), 0)
            / nullif(sum(dt_s) FILTER (WHERE is_step AND charge_limit_kw IS NOT NULL), 0) AS charge_cap_share
    FROM (
        SELECT
            *,
            ts <= start_ts + to_microseconds(CAST($endpoint_s * 1e6 AS BIGINT)) AS at_start,
            ts >= end_ts - to_microseconds(CAST($endpoint_s * 1e6 AS BIGINT)) AS at_end
        FROM trip_rows
    )
    GROUP BY seq
)
SELECT
    $vehicle_id || ':' || strftime(start_ts AT TIME ZONE 'UTC', '%Y%m%dT%H%M%SZ') AS trip_id,
    CAST($vehicle_id AS VARCHAR) AS vehicle_id,
    CAST(start_ts AT TIME ZONE $timezone AS DATE) AS date,
    start_ts,
    end_ts,
    CAST(n_samples AS INTEGER) AS n_samples,
    duration_h,
    driving_h,
    distance_km,
    mean_speed_kmh(distance_km, driving_h) AS mean_speed_kmh,
    aero_macro_term(distance_km, driving_h) AS aero_macro,
    aero,
    aux_term(mean_ambient_c, hvac_share, duration_h) AS aux,
    kinetic,
    kinetic_pos,
    kinetic_neg,
    climb_m,
    descent_m,
    cmf_term(kinetic, distance_km) AS cmf,
    mean_ambient_c,
    hvac_share,
    energy_kwh,
    traction_kwh,
    regen_kwh,
    regen_kwh / nullif(traction_kwh, 0) AS regen_share,
    soc_start_pct,
    soc_end_pct,
    speed_source,
    CAST(lapse_count AS INTEGER) AS lapse_count,
    CAST(longest_lapse_s AS DOUBLE) AS longest_lapse_s,
    CAST(gps_loss_s AS INTEGER) AS gps_loss_s,
    CAST(position_jumps AS INTEGER) AS position_jumps,
    CAST(speed_spikes AS INTEGER) AS speed_spikes,
    CAST(round(dropped_frames) AS INTEGER) AS dropped_frames,
    flagged_share,
    -- Inputs of the extended model (docs/models.md). Net elevation here is the barometric one where
    -- logged, else the smoothed track's; sql/trip_places.sql replaces the track's by the parking
    -- places' where both places are known, and fills park_h and warmup (they need the vehicle's
    -- other trips).
    start_lat,
    start_lon,
    end_lat,
    end_lon,
    start_alt_m,
    end_alt_m,
    start_alt_baro_m,
    end_alt_baro_m,
    net_elevation(start_alt_baro_m, end_alt_baro_m, NULL, NULL, NULL, NULL, NULL, climb_m, descent_m)
        AS net_elevation_m,
    elevation_source(start_alt_baro_m, end_alt_baro_m, NULL, NULL, NULL, NULL, NULL) AS elevation_source,
    hilliness_term(climb_m, descent_m) AS hilliness_m,
    CAST(NULL AS DOUBLE) AS park_h,
    CAST(NULL AS DOUBLE) AS warmup,
    CAST(NULL AS DOUBLE) AS warmup_heat,
    CAST(NULL AS DOUBLE) AS warmup_cool,
    regen_cap_share(charge_cap_share, soc_start_pct) AS regen_cap_share,
    CASE WHEN charge_cap_share IS NOT NULL THEN 'charge_limit' WHEN soc_start_pct IS NOT NULL THEN 'soc' END
        AS regen_cap_source,
    kinetic * regen_cap_share(charge_cap_share, soc_start_pct) AS regen_cap,
    heating_term(mean_ambient_c, hvac_share, duration_h) AS heating,
    cooling_term(mean_ambient_c, hvac_share, duration_h) AS cooling
FROM agg
WHERE distance_km > $min_distance_km
ORDER BY start_ts;
