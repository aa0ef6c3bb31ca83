-- The vehicle_days rows one run wrote, by vehicle and day. Parameter: $run_id.
SELECT vehicle_id, date, shard, status, reason, rows, files, files_fingerprint, run_id, code_version
FROM vehicle_days
WHERE run_id = $run_id
ORDER BY vehicle_id, date;
