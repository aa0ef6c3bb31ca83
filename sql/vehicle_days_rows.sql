-- The 1 Hz rows of the vehicle-days the telemetry view shows (status ok): the report's sample is a
-- share of them (sql/report_telemetry_sample.sql).
SELECT coalesce(sum(rows), 0) FROM vehicle_days WHERE status = 'ok';
