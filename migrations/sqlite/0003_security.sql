-- Identity: who created a user, disabled users, expiring tokens, sessions tied to their token,
-- one-time enrolment codes; the two-person rule and the audit enforced by the database.

ALTER TABLE users ADD COLUMN created_by INTEGER REFERENCES users(id);
ALTER TABLE users ADD COLUMN disabled_at TEXT;

-- NULL: a token from before expiry existed (it expires 90 days after this migration's first
-- start, set below).
ALTER TABLE tokens ADD COLUMN expires_at TEXT;
ALTER TABLE tokens ADD COLUMN label TEXT;
UPDATE tokens SET expires_at = strftime('%Y-%m-%dT%H:%M:%SZ', 'now', '+90 days') WHERE expires_at IS NULL;

-- A session stands for the token it was opened with: revoking the token ends it.
ALTER TABLE sessions ADD COLUMN token_id INTEGER REFERENCES tokens(id);
DELETE FROM sessions;

-- One-time enrolment codes (hashed): a new user exchanges one for its own token.
CREATE TABLE enrolments (
    id          INTEGER PRIMARY KEY,
    user_id     INTEGER NOT NULL REFERENCES users(id),
    hash        TEXT NOT NULL UNIQUE,
    created_by  INTEGER REFERENCES users(id),
    created_at  TEXT NOT NULL,
    expires_at  TEXT NOT NULL,
    used_at     TEXT
);

-- A run cancelled by an operator (it ends `failed` with the reason) and why a run stopped.
ALTER TABLE runs ADD COLUMN cancel_requested_by INTEGER REFERENCES users(id);

-- Approved means frozen: once out of draft, nothing of a package may change but its state, and
-- the state only moves forward (draft → approved → sent, draft/approved → cancelled).
DROP TRIGGER uplinks_immutable;
CREATE TRIGGER uplinks_frozen BEFORE UPDATE OF fields, design, package, sequence, run_id, satellite_id, station_call, satellite_call, created_by, created_at, approved_by, approved_at ON uplinks
WHEN OLD.state <> 'draft'
BEGIN
    SELECT RAISE(ABORT, 'an approved package is immutable');
END;

CREATE TRIGGER uplinks_author_fixed BEFORE UPDATE OF created_by, created_at, sequence, run_id, satellite_id ON uplinks
BEGIN
    SELECT RAISE(ABORT, 'a package keeps its author, sequence and run');
END;

CREATE TRIGGER uplinks_forward_only BEFORE UPDATE OF state ON uplinks
WHEN NOT (
    (OLD.state = NEW.state)
    OR (OLD.state = 'draft' AND NEW.state IN ('approved', 'cancelled'))
    OR (OLD.state = 'approved' AND NEW.state IN ('sent', 'cancelled'))
)
BEGIN
    SELECT RAISE(ABORT, 'an uplink state only moves forward');
END;

CREATE TRIGGER uplinks_state_fixed_after_end BEFORE UPDATE ON uplinks
WHEN OLD.state IN ('sent', 'cancelled')
BEGIN
    SELECT RAISE(ABORT, 'a sent or cancelled package is final');
END;

-- The approver is neither the author nor a user the author created.
CREATE TRIGGER uplinks_two_persons BEFORE UPDATE OF approved_by ON uplinks
WHEN NEW.approved_by IS NOT NULL AND (
    NEW.approved_by = OLD.created_by
    OR (SELECT created_by FROM users WHERE id = NEW.approved_by) IS OLD.created_by
)
BEGIN
    SELECT RAISE(ABORT, 'the approver must be another person than the author and not created by the author');
END;

CREATE TRIGGER uplinks_no_delete BEFORE DELETE ON uplinks
BEGIN
    SELECT RAISE(ABORT, 'uplink packages are never deleted');
END;

CREATE TRIGGER audit_no_update BEFORE UPDATE ON audit
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;

CREATE TRIGGER audit_no_delete BEFORE DELETE ON audit
BEGIN
    SELECT RAISE(ABORT, 'the audit log is append-only');
END;
