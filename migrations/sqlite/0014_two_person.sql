-- The two-person rule over every account one person may hold, expiry and the remaining freeze
-- gaps, enforced by the database as well as the API (issue 22: F1, F13, F17; docs/security.md,
-- "Two-person rule" and "What the database refuses").

-- Who may hold an account: the account itself (depth 0) and every account up its `created_by`
-- chain (its creator held its enrolment code and may have spent it, and so on up). Filled by
-- the database when a user is created (SQLite's triggers cannot recurse with a CTE, so the
-- chain is kept whole here) and never changed.
CREATE TABLE user_lineage (
    user_id      INTEGER NOT NULL REFERENCES users(id),
    ancestor_id  INTEGER NOT NULL REFERENCES users(id),
    depth        INTEGER NOT NULL,
    PRIMARY KEY (user_id, ancestor_id)
);

WITH RECURSIVE chain(user_id, ancestor_id, depth) AS (
    SELECT id, id, 0 FROM users
    UNION
    SELECT c.user_id, u.created_by, c.depth + 1
    FROM chain c JOIN users u ON u.id = c.ancestor_id
    WHERE u.created_by IS NOT NULL AND c.depth < 64
)
INSERT INTO user_lineage (user_id, ancestor_id, depth)
SELECT user_id, ancestor_id, min(depth) FROM chain GROUP BY user_id, ancestor_id;

-- A user's creator must have its own chain recorded, or the new user's would be cut short.
CREATE TRIGGER users_creator_recorded BEFORE INSERT ON users
WHEN NEW.created_by IS NOT NULL AND NOT EXISTS (
    SELECT 1 FROM user_lineage WHERE user_id = NEW.created_by AND ancestor_id = NEW.created_by
)
BEGIN
    SELECT RAISE(ABORT, 'a user''s creator must be a recorded user');
END;

CREATE TRIGGER users_lineage AFTER INSERT ON users
BEGIN
    INSERT INTO user_lineage (user_id, ancestor_id, depth) VALUES (NEW.id, NEW.id, 0);
    INSERT INTO user_lineage (user_id, ancestor_id, depth)
    SELECT NEW.id, ancestor_id, depth + 1 FROM user_lineage WHERE user_id = NEW.created_by;
END;

CREATE TRIGGER user_lineage_no_update BEFORE UPDATE ON user_lineage
BEGIN
    SELECT RAISE(ABORT, 'the creation lineage is append-only');
END;

CREATE TRIGGER user_lineage_no_delete BEFORE DELETE ON user_lineage
BEGIN
    SELECT RAISE(ABORT, 'the creation lineage is append-only');
END;

-- The audit names users by id: a rename would rewrite who did everything, a new creator would
-- move an account out of its lineage. Users are disabled, never deleted.
CREATE TRIGGER users_fixed BEFORE UPDATE ON users
WHEN NEW.id IS NOT OLD.id OR NEW.name IS NOT OLD.name OR NEW.created_by IS NOT OLD.created_by
    OR NEW.created_at IS NOT OLD.created_at
BEGIN
    SELECT RAISE(ABORT, 'a user keeps its id, name, creator and creation time');
END;

CREATE TRIGGER users_no_delete BEFORE DELETE ON users
BEGIN
    SELECT RAISE(ABORT, 'users are never deleted: disable them');
END;

-- One trigger holds every rule of a package's update, checked in this order so that a
-- statement breaking several is refused with the same message on both backends.
DROP TRIGGER uplinks_frozen;
DROP TRIGGER uplinks_author_fixed;
DROP TRIGGER uplinks_forward_only;
DROP TRIGGER uplinks_state_fixed_after_end;
DROP TRIGGER uplinks_two_persons;

CREATE TRIGGER uplinks_guard BEFORE UPDATE ON uplinks
BEGIN
    SELECT RAISE(ABORT, 'a sent or cancelled package is final')
    WHERE OLD.state IN ('sent', 'cancelled');
    SELECT RAISE(ABORT, 'a package keeps its author, sequence and run')
    WHERE NEW.id IS NOT OLD.id OR NEW.created_by IS NOT OLD.created_by
        OR NEW.created_at IS NOT OLD.created_at OR NEW.sequence IS NOT OLD.sequence
        OR NEW.run_id IS NOT OLD.run_id OR NEW.satellite_id IS NOT OLD.satellite_id;
    -- Out of draft nothing of its content changes, and the statement that moves a draft on
    -- cannot change it either (what was approved is what the approver saw).
    SELECT RAISE(ABORT, 'an approved package is immutable')
    WHERE (OLD.state <> 'draft' OR NEW.state IS NOT OLD.state) AND (
        NEW.fields IS NOT OLD.fields OR NEW.design IS NOT OLD.design
        OR NEW.package IS NOT OLD.package OR NEW.station_call IS NOT OLD.station_call
        OR NEW.satellite_call IS NOT OLD.satellite_call);
    SELECT RAISE(ABORT, 'an uplink state only moves forward')
    WHERE NOT (
        (OLD.state = NEW.state)
        OR (OLD.state = 'draft' AND NEW.state IN ('approved', 'cancelled'))
        OR (OLD.state = 'approved' AND NEW.state IN ('sent', 'cancelled')));
    -- Who and when are written by their move alone, and every move writes them.
    SELECT RAISE(ABORT, 'approved_by and approved_at are set by the approval, and only by it')
    WHERE ((NEW.state = 'approved' AND OLD.state = 'draft')
            AND (NEW.approved_by IS NULL OR NEW.approved_at IS NULL))
        OR (NOT (NEW.state = 'approved' AND OLD.state = 'draft')
            AND (NEW.approved_by IS NOT OLD.approved_by OR NEW.approved_at IS NOT OLD.approved_at));
    SELECT RAISE(ABORT, 'sent_by and sent_at are set by marking the package sent, and only by it')
    WHERE ((NEW.state = 'sent' AND OLD.state = 'approved')
            AND (NEW.sent_by IS NULL OR NEW.sent_at IS NULL))
        OR (NOT (NEW.state = 'sent' AND OLD.state = 'approved')
            AND (NEW.sent_by IS NOT OLD.sent_by OR NEW.sent_at IS NOT OLD.sent_at));
    SELECT RAISE(ABORT, 'cancelled_by and cancelled_at are set by the cancel, and only by it')
    WHERE ((NEW.state = 'cancelled' AND OLD.state <> 'cancelled')
            AND (NEW.cancelled_by IS NULL OR NEW.cancelled_at IS NULL))
        OR (NOT (NEW.state = 'cancelled' AND OLD.state <> 'cancelled')
            AND (NEW.cancelled_by IS NOT OLD.cancelled_by OR NEW.cancelled_at IS NOT OLD.cancelled_at));
    -- Past valid_until a package is neither approved nor marked sent (a missing time counts as
    -- expired).
    SELECT RAISE(ABORT, 'an expired package cannot be approved or marked sent')
    WHERE NEW.state IN ('approved', 'sent') AND NEW.state IS NOT OLD.state
        AND coalesce(CAST(json_extract(NEW.fields, '$.valid_until_unix_s') AS INTEGER), 0)
            < CAST(strftime('%s', 'now') AS INTEGER);
    -- No account that may be held by the author's holder approves: the two chains are
    -- disjoint, and both are recorded.
    SELECT RAISE(ABORT, 'two-person rule: the approver and the author may be one person (one account created the other, or both descend from one creator)')
    WHERE NEW.state = 'approved' AND OLD.state = 'draft' AND (
        NEW.approved_by = NEW.created_by
        OR NOT EXISTS (SELECT 1 FROM user_lineage WHERE user_id = NEW.approved_by AND depth = 0)
        OR NOT EXISTS (SELECT 1 FROM user_lineage WHERE user_id = NEW.created_by AND depth = 0)
        OR EXISTS (
            SELECT 1 FROM user_lineage a JOIN user_lineage b ON b.ancestor_id = a.ancestor_id
            WHERE a.user_id = NEW.created_by AND b.user_id = NEW.approved_by));
END;

-- A package is stored as a draft. Only a copy into a new database (`magops db copy`, which
-- writes the packages before any audit entry) stores one further on.
CREATE TRIGGER uplinks_stored_as_draft BEFORE INSERT ON uplinks
WHEN (NEW.state <> 'draft' OR NEW.approved_by IS NOT NULL OR NEW.approved_at IS NOT NULL
        OR NEW.sent_by IS NOT NULL OR NEW.sent_at IS NOT NULL
        OR NEW.cancelled_by IS NOT NULL OR NEW.cancelled_at IS NOT NULL)
    AND EXISTS (SELECT 1 FROM audit)
BEGIN
    SELECT RAISE(ABORT, 'a package is stored as a draft');
END;

-- An audit entry is dated now: its time is RFC 3339 UTC with milliseconds, and it is refused
-- when it is both older than a few seconds and earlier than the latest entry (a copy into a
-- new database writes old entries in their order, which is allowed; a clock set back still
-- logs, its entries being fresh).
CREATE TRIGGER audit_dated_now BEFORE INSERT ON audit
BEGIN
    SELECT RAISE(ABORT, 'an audit time is RFC 3339 UTC with milliseconds')
    WHERE strftime('%Y-%m-%dT%H:%M:%fZ', NEW.at) IS NOT NEW.at;
    SELECT RAISE(ABORT, 'an audit entry cannot be dated before the entries already logged')
    WHERE NEW.at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '-10 seconds')
        AND NEW.at < (SELECT strftime('%Y-%m-%dT%H:%M:%fZ', at, '-10 seconds')
                      FROM audit ORDER BY id DESC LIMIT 1);
END;
