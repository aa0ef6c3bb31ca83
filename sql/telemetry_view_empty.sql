-- The telemetry view while the lake holds no Parquet file yet: the telemetry_1hz columns
-- (docs/contracts.md §2) plus the hive partition column date, and no rows. Queries against it work
-- and return nothing instead of failing with "No files found".
CREATE OR REPLACE VIEW telemetry AS
SELECT
    CAST(NULL AS VARCHAR) AS vehicle_id,
    CAST(NULL AS TIMESTAMPTZ) AS ts,
    CAST(NULL AS VARCHAR) AS source,
    CAST(NULL AS INTEGER) AS source_trip,
    CAST(NULL AS DOUBLE) AS battery_voltage_v,
    CAST(NULL AS DOUBLE) AS battery_current_a,
    CAST(NULL AS DOUBLE) AS battery_power_kw,
    CAST(NULL AS DOUBLE) AS soc_pct,
    CAST(NULL AS DOUBLE) AS gids,
    CAST(NULL AS DOUBLE) AS ambient_c,
    CAST(NULL AS BOOLEAN) AS hvac_on,
    CAST(NULL AS DOUBLE) AS heater_power_w,
    CAST(NULL AS DOUBLE) AS charge_limit_kw,
    CAST(NULL AS DOUBLE) AS discharge_limit_kw,
    CAST(NULL AS DOUBLE) AS speed_can_kmh,
    CAST(NULL AS DOUBLE) AS speed_gps_kmh,
    CAST(NULL AS DOUBLE) AS speed_kmh,
    CAST(NULL AS VARCHAR) AS speed_source,
    CAST(NULL AS DOUBLE) AS lat,
    CAST(NULL AS DOUBLE) AS lon,
    CAST(NULL AS DOUBLE) AS alt_m,
    CAST(NULL AS DOUBLE) AS alt_smooth_m,
    CAST(NULL AS DOUBLE) AS step_distance_km,
    CAST(NULL AS DOUBLE) AS accel_mps2,
    CAST(NULL AS DOUBLE) AS step_energy_kwh,
    CAST(NULL AS INTEGER) AS n_frames,
    CAST(NULL AS DOUBLE) AS lapse_s,
    CAST(NULL AS BOOLEAN) AS is_lapse,
    CAST(NULL AS BOOLEAN) AS gps_fix,
    CAST(NULL AS BOOLEAN) AS position_jump,
    CAST(NULL AS BOOLEAN) AS speed_spike,
    CAST(NULL AS BOOLEAN) AS charging,
    CAST(NULL AS DATE) AS date
WHERE false;
