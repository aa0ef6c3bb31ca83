-- Per vehicle: the newest day with telemetry (status ok) and the newest day processed at all, with
-- that day's status and reason (what the freshness check shows beside the uploads' age).
SELECT
    vehicle_id,
    max(date) FILTER (WHERE status = 'ok') AS last_ok_day,
    max(date) AS last_day,
    arg_max(status, date) AS last_status,
    arg_max(reason, date) AS last_reason
FROM vehicle_days
GROUP BY vehicle_id
ORDER BY vehicle_id;
