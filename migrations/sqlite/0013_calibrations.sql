-- Multi-pass calibrations (docs/calibrations.md): a satellite's magnetometer bias from all the
-- passes that start in [from_utc, to_utc), queued and worked like a run (a lease while a worker
-- holds it). `result` is the JSON document of docs/calibrations.md.
CREATE TABLE calibrations (
    id                 INTEGER PRIMARY KEY,
    satellite_id       INTEGER NOT NULL REFERENCES satellites(id),
    from_utc           TEXT NOT NULL,
    to_utc             TEXT NOT NULL,
    status             TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
    estimator_version  TEXT NOT NULL,
    attempts           INTEGER NOT NULL DEFAULT 0,
    error              TEXT,
    result             TEXT,
    requested_by       INTEGER REFERENCES users(id),
    created_at         TEXT NOT NULL,
    started_at         TEXT,
    finished_at        TEXT,
    lease_owner        TEXT,
    lease_until        TEXT
);
CREATE INDEX calibrations_by_satellite ON calibrations (satellite_id, id);
CREATE INDEX calibrations_by_status ON calibrations (status, id);
