-- 1 Hz rows for the report's four-quadrant plot: a fixed-seed sample, so reruns draw the same figure.
-- The sample size cannot be a prepared parameter in DuckDB; pipelines.report.stage writes it into the
-- text as an integer it has converted itself.
SELECT accel_mps2, battery_power_kw, speed_kmh
FROM telemetry
WHERE accel_mps2 IS NOT NULL AND battery_power_kw IS NOT NULL
USING SAMPLE reservoir(__ROWS__ ROWS) REPEATABLE (7);
