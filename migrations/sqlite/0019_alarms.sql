-- Housekeeping and alarms (issue 24, docs/housekeeping.md).
--
-- A frame's time on the housekeeping axis: its reception time, else its on-board time
-- corrected by the pass's clock offset; NULL with neither (such a frame is not on the axis).
-- Frames stored before this migration take their reception time.
ALTER TABLE frames ADD COLUMN time_utc TEXT;
UPDATE frames SET time_utc = received_utc;
CREATE INDEX frames_by_time ON frames (time_utc);

-- A satellite's limit set, as its JSON document (`domain::alarms::AlarmLimits`). Without a row
-- the satellite has the SiriusSat defaults.
CREATE TABLE alarm_limits (
    satellite_id INTEGER PRIMARY KEY REFERENCES satellites(id) ON DELETE CASCADE,
    limits       TEXT NOT NULL,
    updated_by   INTEGER REFERENCES users(id),
    updated_at   TEXT NOT NULL
);

-- An alarm is open until an operator acknowledges it; while it is open, more violations of
-- its field at its severity count on it (`violations`, `last_*`) instead of opening another.
CREATE TABLE alarms (
    id            INTEGER PRIMARY KEY,
    satellite_id  INTEGER NOT NULL REFERENCES satellites(id),
    field         TEXT NOT NULL,
    severity      TEXT NOT NULL CHECK (severity IN ('warning', 'critical')),
    state         TEXT NOT NULL CHECK (state IN ('open', 'acknowledged')),
    limit_text    TEXT NOT NULL,
    violations    INTEGER NOT NULL,
    first_pass_id INTEGER NOT NULL REFERENCES passes(id),
    first_frame   INTEGER NOT NULL,
    first_utc     TEXT,
    first_value   REAL NOT NULL,
    last_pass_id  INTEGER NOT NULL REFERENCES passes(id),
    last_frame    INTEGER NOT NULL,
    last_utc      TEXT,
    last_value    REAL NOT NULL,
    opened_at     TEXT NOT NULL,
    acked_at      TEXT,
    acked_by      INTEGER REFERENCES users(id)
);
CREATE UNIQUE INDEX alarms_one_open ON alarms (satellite_id, field, severity) WHERE state = 'open';
CREATE INDEX alarms_by_state ON alarms (state, id);
