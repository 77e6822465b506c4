-- Uplink packages with the two-person rule: draft → approved → sent, or cancelled.
ALTER TABLE satellites ADD COLUMN uplink_seq INTEGER NOT NULL DEFAULT 0;

CREATE TABLE uplinks (
    id            INTEGER PRIMARY KEY,
    satellite_id  INTEGER NOT NULL REFERENCES satellites(id),
    run_id        INTEGER NOT NULL REFERENCES runs(id),
    sequence      INTEGER NOT NULL,
    state         TEXT NOT NULL CHECK (state IN ('draft', 'approved', 'sent', 'cancelled')),
    fields        TEXT NOT NULL,            -- JSON of the encoded fields
    design        TEXT,                     -- JSON of the gain design figures, when proposed
    package       BLOB NOT NULL,
    station_call  TEXT NOT NULL,
    satellite_call TEXT NOT NULL,
    created_by    INTEGER NOT NULL REFERENCES users(id),
    created_at    TEXT NOT NULL,
    approved_by   INTEGER REFERENCES users(id),
    approved_at   TEXT,
    sent_by       INTEGER REFERENCES users(id),
    sent_at       TEXT,
    cancelled_by  INTEGER REFERENCES users(id),
    cancelled_at  TEXT,
    UNIQUE (satellite_id, sequence)
);

-- An approved or sent package is immutable: only its state may move on.
CREATE TRIGGER uplinks_immutable BEFORE UPDATE OF fields, package, sequence, run_id, satellite_id ON uplinks
WHEN OLD.state <> 'draft'
BEGIN
    SELECT RAISE(ABORT, 'an approved package is immutable');
END;

-- Per-satellite limits an uplink must respect (JSON; defaults in the code when NULL).
ALTER TABLE satellites ADD COLUMN limits TEXT;
