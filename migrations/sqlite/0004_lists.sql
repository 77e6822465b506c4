-- Lists by cursor, newest first, and duplicate uploads (issue 13).
-- A satellite's passes, uplinks by id (the list order; the old passes index is by start time).
CREATE INDEX passes_by_satellite_id ON passes (satellite_id, id);
CREATE INDEX uplinks_by_satellite ON uplinks (satellite_id, id);
-- The audit log filtered by action or object, newest first.
CREATE INDEX audit_by_action ON audit (action, id);
CREATE INDEX audit_by_object ON audit (object, id);
-- An upload of bytes already stored for the satellite is refused (409) by their SHA-256.
CREATE INDEX uploads_by_sha256 ON uploads (sha256);
