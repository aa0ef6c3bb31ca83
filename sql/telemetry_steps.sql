-- telemetry_steps: one vehicle's 1 Hz telemetry from the given Parquet files, with the per-step
-- quantities every trip and segment regressor sums. Step i is the interval from the previous row to
-- row i, and everything about it (distance, energy, v^2 change, altitude change, time) sits on row i.
--
-- Parameters:
--   $files        VARCHAR[]  telemetry_1hz partitions to read (quarantined ones already left out)
--   $vehicle_id   VARCHAR
--   $moving_kmh   DOUBLE     a second is "moving" above this CAN speed (and never while charging)
--   $moving_gps_kmh DOUBLE   the same for GPS-derived speed, higher: position noise moves a parked car
--   $gap_s        DOUBLE     a time step longer than this is a logger gap (ends a trip)
--   $lapse_s      DOUBLE     a time step longer than this is a lapse (quality evidence), 3 s at 1 Hz
--   $on_power_kw  DOUBLE     the car is on where |battery power| reaches this (auxiliaries, climate)
--   $on_current_a DOUBLE     ... or |battery current| reaches this (or it moves, or the climate is on)
--   $ingest_bridge_s DOUBLE  ingest integrated the steps up to this long; longer ones are bridged here
--   $soc_window_s, $soc_calibration_pct, $max_kwh_per_soc_pct  the SOC estimate of a bridged lapse
--
-- Why we recompute dt from ts: ingest leaves lapse_s NULL on the first row of each partition, so at
-- local midnight the step is missing from the file; we rebuild it from the previous day's last row
-- (the reader always passes the neighbouring days), with the same trapezoid rules as ingest.
--
-- Lapses: ingest integrates nothing across a step longer than $ingest_bridge_s (60 s). Here every
-- longer step up to $gap_s (a lapse, not a key-off) within one source_trip is bridged by the
-- trapezoid of the samples on both sides: (P_before + P_after) / 2 * dt for energy, the same with
-- |speed| for distance; the energy by the state of charge lost across the gap where the battery
-- reports it (CTEs soc_marks, soc_calibrated). A step longer than $gap_s or across a source_trip
-- change keeps ingest's value (nothing) and ends a trip.
CREATE OR REPLACE TEMP TABLE telemetry_steps AS
WITH raw AS (
    SELECT
        ts, source_trip, speed_kmh, step_distance_km, step_energy_kwh, battery_power_kw, battery_current_a,
        alt_smooth_m, ambient_c, hvac_on, soc_pct, coalesce(charging, false) AS charging,
        gps_fix, position_jump, speed_spike, is_lapse, lapse_s, n_frames, speed_source, quality_flags,
        lat, lon, alt_m, alt_baro_m, charge_limit_kw
    -- quality_flags is new in ingest-2: the empty relation gives it (NULL) to a lake of older partitions.
    -- alt_baro_m (barometric or CAN altitude, m) is read where a source logs it; no format does yet,
    -- so it is NULL and the trips' elevation falls back to GPS (sql/trip_places.sql). A speed trace
    -- (ev-energy predict) has no position, raw altitude or charge limit: NULL too.
    FROM (
        FROM read_parquet($files, hive_partitioning = true, union_by_name = true)
        UNION ALL BY NAME
        SELECT
            CAST(NULL AS INTEGER) AS quality_flags, CAST(NULL AS DOUBLE) AS alt_baro_m,
            CAST(NULL AS DOUBLE) AS lat, CAST(NULL AS DOUBLE) AS lon, CAST(NULL AS DOUBLE) AS alt_m,
            CAST(NULL AS DOUBLE) AS charge_limit_kw
        WHERE false
    )
    WHERE vehicle_id = $vehicle_id
),
lagged AS (
    SELECT
        *,
        lag(ts) OVER w AS prev_ts,
        lag(speed_kmh) OVER w AS prev_speed_kmh,
        lag(alt_smooth_m) OVER w AS prev_alt_m,
        lag(battery_power_kw) OVER w AS prev_power_kw,
        lag(soc_pct) OVER w AS prev_soc_pct,
        lag(source_trip) OVER w AS prev_source_trip,
        lag(ts) OVER w IS NOT NULL AND source_trip IS DISTINCT FROM lag(source_trip) OVER w AS trip_change,
        lag(car_on) OVER w AS prev_on
    FROM (
        SELECT
            *,
            -- The car is on (a trip's idle seconds before leaving and after arriving): moving, the
            -- climate on, or battery power or current beyond the standby draw; never while charging.
            NOT charging AND (
                abs(speed_kmh) > CASE WHEN speed_source = 'gps' THEN $moving_gps_kmh ELSE $moving_kmh END
                OR coalesce(hvac_on, false)
                OR abs(battery_power_kw) >= $on_power_kw
                OR abs(battery_current_a) >= $on_current_a
            ) IS TRUE AS car_on
        FROM raw
    )
    WINDOW w AS (ORDER BY ts)
),
stepped AS (
    SELECT
        *,
        epoch(ts - prev_ts) AS dt_s,
        -- Step distance and energy: ingest's value where it integrated the step; a step it left
        -- empty (a lapse longer than ingest bridges, the first row of a partition) up to $gap_s
        -- within one source_trip by the trapezoid of the samples on both sides (one side alone
        -- where the other is missing); a longer step or a source_trip change: nothing (ends a trip).
        -- Reverse speeds are negative: distance counts |v|.
        CASE
            WHEN prev_ts IS NULL THEN NULL
            WHEN lapse_s <= $ingest_bridge_s AND step_distance_km IS NOT NULL THEN step_distance_km
            WHEN epoch(ts - prev_ts) <= $gap_s AND NOT trip_change
                THEN (abs(coalesce(speed_kmh, prev_speed_kmh, 0)) + abs(coalesce(prev_speed_kmh, speed_kmh, 0)))
                     / 2 * epoch(ts - prev_ts) / 3600
            ELSE step_distance_km
        END AS d_km,
        CASE
            WHEN prev_ts IS NULL THEN NULL
            WHEN lapse_s <= $ingest_bridge_s AND step_energy_kwh IS NOT NULL THEN step_energy_kwh
            WHEN epoch(ts - prev_ts) <= $gap_s AND NOT trip_change
                THEN (coalesce(battery_power_kw, prev_power_kw, 0) + coalesce(prev_power_kw, battery_power_kw, 0))
                     / 2 * epoch(ts - prev_ts) / 3600
            ELSE step_energy_kwh
        END AS e_kwh,
        epoch(ts - prev_ts) > $soc_bridge_s AND epoch(ts - prev_ts) <= $gap_s AND NOT trip_change AS soc_bridged,
        prev_soc_pct - soc_pct AS dsoc
    FROM lagged
),
soc_numbered AS (
    -- Every running count over the steps, in one window sort (each distinct window is a sort of
    -- every row and column).
    --
    -- What the battery's own count says around a lapse. A reported SOC is quantised (0.1 % on a
    -- Leaf, about 24 Wh), but where it steps from one value to the next the true SOC is at the
    -- boundary between them, within the second: such a step is an exact mark. mark_idx numbers the
    -- last mark at or before the row. Why DECIMAL: DuckDB adds a window frame's doubles in blocks
    -- counted from the pass's first row, so the same second got other bits when its pass started on
    -- another day (a range is built in batches, a daily run reads two days). Summed exactly, in
    -- DECIMAL(38, 18) (1e-18 kWh or % per step, far below a double's precision here), and rounded
    -- once, a second's values no longer depend on where its pass began, nor on the order of a sum.
    --
    -- e_cum, soc_cum: running exact sums of the logged steps' energy and SOC lost (each step at most
    -- $soc_bridge_s long, not charging; e_count, soc_count how many steps they hold), read at both
    -- ends of a bridged step's SOC window (CTE soc_marks).
    SELECT
        *,
        sum(CASE WHEN logged THEN coalesce(CAST(e_kwh AS DECIMAL(38, 18)), 0) ELSE 0 END) OVER running AS e_run,
        sum(CASE WHEN logged THEN 0 ELSE 1 END) OVER running AS unlogged_run,
        count(mark_soc) OVER running AS mark_idx,
        -- Running count of trip-ending events: two moving seconds belong to one trip only if no such
        -- event lies after the first and up to the second.
        sum(CASE WHEN breaks_trip THEN 1 ELSE 0 END) OVER running AS break_count,
        -- Running count of on-runs: consecutive car-on rows with no trip-ending event between them share
        -- one on_run (an off row belongs to none that matters: trips take only car-on rows' ends).
        sum(CASE WHEN car_on AND (breaks_trip OR NOT coalesce(prev_on, false)) THEN 1 ELSE 0 END)
            OVER running AS on_run,
        sum(CASE WHEN logged AND dsoc IS NOT NULL THEN CAST(e_kwh AS DECIMAL(38, 18)) END) OVER running AS e_cum,
        count(CASE WHEN logged AND dsoc IS NOT NULL THEN e_kwh END) OVER running AS e_count,
        sum(CASE WHEN logged AND e_kwh IS NOT NULL THEN CAST(dsoc AS DECIMAL(38, 18)) END) OVER running AS soc_cum,
        count(CASE WHEN logged AND e_kwh IS NOT NULL THEN dsoc END) OVER running AS soc_count
    FROM (
        SELECT
            *,
            CASE WHEN logged AND dsoc <> 0 THEN (soc_pct + prev_soc_pct) / 2 END AS mark_soc,
            -- Events that end a trip wherever they fall between two moving seconds.
            (dt_s > $gap_s) OR charging OR trip_change AS breaks_trip
        FROM (SELECT *, coalesce(dt_s <= $soc_bridge_s AND NOT charging, false) AS logged FROM stepped)
    )
    WINDOW running AS (ORDER BY ts ROWS UNBOUNDED PRECEDING)
),
soc_mark_rows AS (
    -- Each mark: SOC boundary, running logged energy there, running count of the steps not logged there.
    SELECT
        mark_idx, mark_soc, e_run - CAST(e_kwh / 2 AS DECIMAL(38, 18)) AS mark_e, unlogged_run AS mark_unlogged,
        ts AS mark_ts
    FROM soc_numbered
    WHERE mark_soc IS NOT NULL
),
soc_sums AS (
    -- Only what the as-of joins read: they sort their right side with every column it carries.
    SELECT ts, e_cum, e_count, soc_cum, soc_count FROM soc_numbered
),
soc_marks AS (
    -- The bridged steps, the only ones calibrated. e_window, soc_window: the energy and the SOC
    -- lost of the logged steps within $soc_window_s either side, the running sums at the window's
    -- last row less those before its first (as-of joins; ts is unique per vehicle,
    -- docs/contracts.md, as the running sums' ROWS frame needs). A DECIMAL difference is exact: the
    -- same number as the sum of the window's steps (until this a range join of every bridged step
    -- against every row, the statement's slowest operator), and NULL, as that sum, where the window
    -- holds no such step. Then the last mark at or before the step (number mark_idx) and the first
    -- one after it (mark_idx + 1), joined by number rather than found by last_value/first_value
    -- IGNORE NULLS over unbounded frames, which scan every parked hour.
    SELECT
        b.ts,
        b.dt_s,
        b.dsoc,
        b.e_kwh,
        CASE WHEN hi.e_count > coalesce(lo.e_count, 0) THEN CAST(hi.e_cum - coalesce(lo.e_cum, 0) AS DOUBLE) END
            AS e_window,
        CASE WHEN hi.soc_count > coalesce(lo.soc_count, 0) THEN CAST(hi.soc_cum - coalesce(lo.soc_cum, 0) AS DOUBLE) END
            AS soc_window,
        pb.mark_soc AS mark_before_soc,
        pb.mark_e AS mark_before_e,
        pb.mark_unlogged AS mark_before_unlogged,
        pb.mark_ts AS mark_before_ts,
        pa.mark_soc AS mark_after_soc,
        pa.mark_e AS mark_after_e,
        pa.mark_unlogged AS mark_after_unlogged,
        pa.mark_ts AS mark_after_ts
    FROM (SELECT ts, dt_s, dsoc, e_kwh, mark_idx FROM soc_numbered WHERE soc_bridged) AS b
    ASOF JOIN soc_sums AS hi ON b.ts + to_seconds($soc_window_s) >= hi.ts
    ASOF LEFT JOIN soc_sums AS lo ON b.ts - to_seconds($soc_window_s) > lo.ts
    LEFT JOIN soc_mark_rows AS pb ON pb.mark_idx = b.mark_idx
    LEFT JOIN soc_mark_rows AS pa ON pa.mark_idx = b.mark_idx + 1
),
soc_calibrated AS (
    -- A lapse's energy (a step longer than $soc_bridge_s, up to $gap_s) from the battery's own count
    -- rather than the trapezoid of its two ends, which misses what the car did in between:
    --   1. between the marks on either side (a lapse is no mark), both within $soc_window_s and with
    --      no unlogged step between them but lapses: the SOC lost between the marks times the energy
    --      per percent, less the logged energy between them, is the lapses' energy, shared among
    --      them by duration;
    --   2. else the reported SOC lost across the lapse times the energy per percent;
    --   3. else (no SOC, too little logged around to calibrate, a ratio no pack has) the trapezoid.
    -- A mark's second holds the SOC boundary somewhere inside it: half its step's energy is counted
    -- on each side. The energy per percent carries the pack's capacity and voltage at that moment;
    -- it is trusted where the logged steps around lost at least $soc_calibration_pct. Over the
    -- bridged steps alone (a few dozen in a pass), not every row: a pair's lapses are all bridged.
    SELECT
        ts,
        CASE
            WHEN NOT calibrated THEN e_kwh
            WHEN marks_usable
                THEN (avg(kwh_per_pct) OVER pair * (mark_before_soc - mark_after_soc)
                      - CAST(mark_after_e - mark_before_e AS DOUBLE)) * dt_s / sum(dt_s) OVER pair
            WHEN dsoc IS NOT NULL THEN kwh_per_pct * dsoc
            ELSE e_kwh
        END AS e_kwh
    FROM (
        SELECT
            *,
            e_window / soc_window AS kwh_per_pct,
            coalesce(soc_window >= $soc_calibration_pct AND e_window / soc_window BETWEEN 0 AND $max_kwh_per_soc_pct, false)
                AS calibrated,
            coalesce(
                epoch(ts - mark_before_ts) <= $soc_window_s
                AND epoch(mark_after_ts - ts) <= $soc_window_s
                -- every unlogged step between the marks is a lapse of this pair
                AND mark_after_unlogged - mark_before_unlogged
                    = count(*) OVER (PARTITION BY mark_before_ts, mark_after_ts),
                false
            ) AS marks_usable
        FROM soc_marks
    )
    -- In time order: a pair's sums add its lapses in one order whatever else the pass held.
    WINDOW pair AS (
        PARTITION BY mark_before_ts, mark_after_ts, marks_usable AND calibrated
        ORDER BY ts ROWS BETWEEN UNBOUNDED PRECEDING AND UNBOUNDED FOLLOWING
    )
),
calibrated AS (
    -- Every row, a bridged step with its calibrated energy.
    SELECT n.* REPLACE (CASE WHEN n.soc_bridged THEN c.e_kwh ELSE n.e_kwh END AS e_kwh)
    FROM soc_numbered AS n
    LEFT JOIN soc_calibrated AS c ON c.ts = n.ts
),
flagged AS (
    SELECT
        *,
        -- Reversing (a negative, signed speed) is moving too.
        abs(speed_kmh) > CASE WHEN speed_source = 'gps' THEN $moving_gps_kmh ELSE $moving_kmh END
            AND NOT charging AS moving,
        coalesce(is_lapse, false) OR (lapse_s IS NULL AND dt_s > $lapse_s) AS lapse_step,
        -- Positive and negative parts of the trapezoid of battery power over the step; where power
        -- changes sign inside the step the crossing splits the trapezoid into two triangles. Where
        -- the step energy is not that trapezoid (ingest integrates nothing across a long gap or a
        -- source_trip change, or a power is missing) the parts follow the step energy's sign, so that
        -- energy = traction - regen holds on every step.
        CASE
            WHEN prev_power_kw IS NULL OR battery_power_kw IS NULL
              OR abs((prev_power_kw + battery_power_kw) / 2 * dt_s / 3600 - e_kwh) > 1e-9 + 1e-6 * abs(e_kwh)
                THEN greatest(e_kwh, 0)
            WHEN prev_power_kw >= 0 AND battery_power_kw >= 0 THEN (prev_power_kw + battery_power_kw) / 2 * dt_s / 3600
            WHEN prev_power_kw <= 0 AND battery_power_kw <= 0 THEN 0
            ELSE greatest(prev_power_kw, battery_power_kw) ^ 2
                 / (2 * abs(battery_power_kw - prev_power_kw)) * dt_s / 3600
        END AS pos_kwh,
        CASE
            WHEN prev_power_kw IS NULL OR battery_power_kw IS NULL
              OR abs((prev_power_kw + battery_power_kw) / 2 * dt_s / 3600 - e_kwh) > 1e-9 + 1e-6 * abs(e_kwh)
                THEN greatest(-e_kwh, 0)
            WHEN prev_power_kw <= 0 AND battery_power_kw <= 0 THEN -(prev_power_kw + battery_power_kw) / 2 * dt_s / 3600
            WHEN prev_power_kw >= 0 AND battery_power_kw >= 0 THEN 0
            ELSE least(prev_power_kw, battery_power_kw) ^ 2
                 / (2 * abs(battery_power_kw - prev_power_kw)) * dt_s / 3600
        END AS neg_kwh,
        speed_kmh ^ 2 * d_km AS aero_step,
        speed_kmh ^ 2 - prev_speed_kmh ^ 2 AS dv2,
        greatest(alt_smooth_m - prev_alt_m, 0) AS climb_step,
        greatest(prev_alt_m - alt_smooth_m, 0) AS descent_step
    FROM calibrated
)
SELECT
    ts, prev_ts, dt_s, source_trip, speed_kmh, speed_source, d_km, e_kwh, pos_kwh, neg_kwh,
    aero_step, dv2, climb_step, descent_step, ambient_c, hvac_on, soc_pct, charging, moving,
    breaks_trip, lapse_step, gps_fix, position_jump, speed_spike, n_frames, quality_flags, car_on,
    lat, lon, alt_m, alt_smooth_m, alt_baro_m, charge_limit_kw, break_count, on_run
FROM flagged
ORDER BY ts;
