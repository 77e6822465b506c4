-- The mission's webhook and its durable outbox: an event is written in the transaction of what
-- caused it, delivered with retries and back-off, and each delivery is audited.
CREATE TABLE webhook (
    id          INTEGER PRIMARY KEY CHECK (id = 1),   -- one per mission
    url         TEXT NOT NULL,
    set_by      INTEGER REFERENCES users(id),
    set_at      TEXT NOT NULL
);

CREATE TABLE webhook_events (
    id               INTEGER PRIMARY KEY,
    kind             TEXT NOT NULL,     -- uplink.awaiting_approval | run.failed | tle.stale | pass.unsent_package
    object           TEXT NOT NULL,
    dedupe           TEXT UNIQUE,        -- an event that must be sent once (a stale TLE, a pass)
    payload          TEXT NOT NULL,      -- JSON
    created_at       TEXT NOT NULL,
    attempts         INTEGER NOT NULL DEFAULT 0,
    next_attempt_at  TEXT NOT NULL,
    delivered_at     TEXT,
    gave_up_at       TEXT,
    last_error       TEXT
);
CREATE INDEX webhook_events_due ON webhook_events (delivered_at, gave_up_at, next_attempt_at);
