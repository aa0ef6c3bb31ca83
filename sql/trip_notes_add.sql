-- An analyst's note (and optional keep/exclude decision) on a trip; the pipeline never deletes notes.
INSERT INTO trip_notes (trip_id, author, note, decision) VALUES ($trip_id, $author, $note, $decision);
