"""Ingest: raw logger dumps of every supported format to validated 1 Hz telemetry."""
