-- trip_notes: analysts' notes and decisions on trips. The pipeline never deletes from it; trip ids are
-- stable across reruns (vehicle + start time), so a note keeps pointing at its trip.
CREATE TABLE IF NOT EXISTS trip_notes (
    trip_id     VARCHAR NOT NULL,
    noted_at    TIMESTAMPTZ NOT NULL DEFAULT current_timestamp,
    author      VARCHAR,
    note        VARCHAR NOT NULL,
    decision    VARCHAR CHECK (decision IS NULL OR decision IN ('keep', 'exclude')),
    PRIMARY KEY (trip_id, noted_at)
);
COMMENT ON TABLE trip_notes IS 'Analysts'' notes on trips, keyed by trip_id (+ noted_at); never deleted by the pipeline. Add rows with Warehouse.add_trip_note (the published copy is read-only).';
COMMENT ON COLUMN trip_notes.trip_id IS 'trips.trip_id (<vehicle_id>:<start UTC YYYYMMDDTHHMMSSZ>); may outlive the trip if the data changes';
COMMENT ON COLUMN trip_notes.noted_at IS 'When the note was written, UTC';
COMMENT ON COLUMN trip_notes.author IS 'Who wrote the note';
COMMENT ON COLUMN trip_notes.note IS 'Free text';
COMMENT ON COLUMN trip_notes.decision IS 'Optional analyst decision for screening: keep or exclude (NULL = note only)';
