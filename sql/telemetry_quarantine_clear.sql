-- No quarantine file in the lake: no vehicle-day is left out of the telemetry view.
DELETE FROM telemetry_quarantine;
