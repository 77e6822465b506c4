-- The two-person rule over every account one person may hold, expiry and the remaining freeze
-- gaps, enforced by the database as well as the API (issue 22: F1, F13, F17; docs/security.md,
-- "Two-person rule" and "What the database refuses"). The same rules and messages as
-- migrations/sqlite/0014_two_person.sql.

-- Who may hold an account: the account itself (depth 0) and every account up its `created_by`
-- chain. Filled by the database when a user is created and never changed.
CREATE TABLE user_lineage (
    user_id      BIGINT NOT NULL REFERENCES users(id),
    ancestor_id  BIGINT NOT NULL REFERENCES users(id),
    depth        BIGINT NOT NULL,
    PRIMARY KEY (user_id, ancestor_id)
);

WITH RECURSIVE chain(user_id, ancestor_id, depth) AS (
    SELECT id, id, 0::bigint FROM users
    UNION
    SELECT c.user_id, u.created_by, c.depth + 1
    FROM chain c JOIN users u ON u.id = c.ancestor_id
    WHERE u.created_by IS NOT NULL AND c.depth < 64
)
INSERT INTO user_lineage (user_id, ancestor_id, depth)
SELECT user_id, ancestor_id, min(depth) FROM chain GROUP BY user_id, ancestor_id;

CREATE FUNCTION users_creator_recorded() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF NEW.created_by IS NOT NULL AND NOT EXISTS (
        SELECT 1 FROM user_lineage WHERE user_id = NEW.created_by AND ancestor_id = NEW.created_by
    ) THEN
        RAISE EXCEPTION 'a user''s creator must be a recorded user';
    END IF;
    RETURN NEW;
END;
$$;
CREATE TRIGGER users_creator_recorded BEFORE INSERT ON users
FOR EACH ROW EXECUTE FUNCTION users_creator_recorded();

CREATE FUNCTION users_lineage() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    INSERT INTO user_lineage (user_id, ancestor_id, depth) VALUES (NEW.id, NEW.id, 0);
    INSERT INTO user_lineage (user_id, ancestor_id, depth)
    SELECT NEW.id, ancestor_id, depth + 1 FROM user_lineage WHERE user_id = NEW.created_by;
    RETURN NULL;
END;
$$;
CREATE TRIGGER users_lineage AFTER INSERT ON users
FOR EACH ROW EXECUTE FUNCTION users_lineage();

CREATE TRIGGER user_lineage_no_update BEFORE UPDATE ON user_lineage
FOR EACH ROW EXECUTE FUNCTION magops_refuse('the creation lineage is append-only');
CREATE TRIGGER user_lineage_no_delete BEFORE DELETE ON user_lineage
FOR EACH ROW EXECUTE FUNCTION magops_refuse('the creation lineage is append-only');
CREATE TRIGGER user_lineage_no_truncate BEFORE TRUNCATE ON user_lineage
FOR EACH STATEMENT EXECUTE FUNCTION magops_refuse('the creation lineage is append-only');

-- The audit names users by id: a rename would rewrite who did everything, a new creator would
-- move an account out of its lineage. Users are disabled, never deleted.
CREATE TRIGGER users_fixed BEFORE UPDATE ON users
FOR EACH ROW WHEN (NEW.id IS DISTINCT FROM OLD.id OR NEW.name IS DISTINCT FROM OLD.name
    OR NEW.created_by IS DISTINCT FROM OLD.created_by OR NEW.created_at IS DISTINCT FROM OLD.created_at)
EXECUTE FUNCTION magops_refuse('a user keeps its id, name, creator and creation time');
CREATE TRIGGER users_no_delete BEFORE DELETE ON users
FOR EACH ROW EXECUTE FUNCTION magops_refuse('users are never deleted: disable them');
CREATE TRIGGER users_no_truncate BEFORE TRUNCATE ON users
FOR EACH STATEMENT EXECUTE FUNCTION magops_refuse('users are never deleted: disable them');

-- One trigger holds every rule of a package's update, checked in this order so that a
-- statement breaking several is refused with the same message on both backends (PostgreSQL
-- fires several triggers by name, SQLite by creation).
DROP TRIGGER uplinks_frozen ON uplinks;
DROP TRIGGER uplinks_author_fixed ON uplinks;
DROP TRIGGER uplinks_forward_only ON uplinks;
DROP TRIGGER uplinks_state_fixed_after_end ON uplinks;
DROP TRIGGER uplinks_two_persons ON uplinks;
DROP FUNCTION uplinks_two_persons();

CREATE FUNCTION uplinks_guard() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
    moved boolean := NEW.state IS DISTINCT FROM OLD.state;
    approving boolean := OLD.state = 'draft' AND NEW.state = 'approved';
    sending boolean := OLD.state = 'approved' AND NEW.state = 'sent';
    cancelling boolean := OLD.state <> 'cancelled' AND NEW.state = 'cancelled';
BEGIN
    IF OLD.state IN ('sent', 'cancelled') THEN
        RAISE EXCEPTION 'a sent or cancelled package is final';
    END IF;
    IF NEW.id IS DISTINCT FROM OLD.id OR NEW.created_by IS DISTINCT FROM OLD.created_by
        OR NEW.created_at IS DISTINCT FROM OLD.created_at OR NEW.sequence IS DISTINCT FROM OLD.sequence
        OR NEW.run_id IS DISTINCT FROM OLD.run_id OR NEW.satellite_id IS DISTINCT FROM OLD.satellite_id THEN
        RAISE EXCEPTION 'a package keeps its author, sequence and run';
    END IF;
    -- Out of draft nothing of its content changes, and the statement that moves a draft on
    -- cannot change it either (what was approved is what the approver saw).
    IF (OLD.state <> 'draft' OR moved) AND (
        NEW.fields IS DISTINCT FROM OLD.fields OR NEW.design IS DISTINCT FROM OLD.design
        OR NEW.package IS DISTINCT FROM OLD.package OR NEW.station_call IS DISTINCT FROM OLD.station_call
        OR NEW.satellite_call IS DISTINCT FROM OLD.satellite_call) THEN
        RAISE EXCEPTION 'an approved package is immutable';
    END IF;
    IF NOT ((OLD.state = NEW.state)
        OR (OLD.state = 'draft' AND NEW.state IN ('approved', 'cancelled'))
        OR (OLD.state = 'approved' AND NEW.state IN ('sent', 'cancelled'))) THEN
        RAISE EXCEPTION 'an uplink state only moves forward';
    END IF;
    -- Who and when are written by their move alone, and every move writes them.
    IF (approving AND (NEW.approved_by IS NULL OR NEW.approved_at IS NULL))
        OR (NOT approving AND (NEW.approved_by IS DISTINCT FROM OLD.approved_by
            OR NEW.approved_at IS DISTINCT FROM OLD.approved_at)) THEN
        RAISE EXCEPTION 'approved_by and approved_at are set by the approval, and only by it';
    END IF;
    IF (sending AND (NEW.sent_by IS NULL OR NEW.sent_at IS NULL))
        OR (NOT sending AND (NEW.sent_by IS DISTINCT FROM OLD.sent_by
            OR NEW.sent_at IS DISTINCT FROM OLD.sent_at)) THEN
        RAISE EXCEPTION 'sent_by and sent_at are set by marking the package sent, and only by it';
    END IF;
    IF (cancelling AND (NEW.cancelled_by IS NULL OR NEW.cancelled_at IS NULL))
        OR (NOT cancelling AND (NEW.cancelled_by IS DISTINCT FROM OLD.cancelled_by
            OR NEW.cancelled_at IS DISTINCT FROM OLD.cancelled_at)) THEN
        RAISE EXCEPTION 'cancelled_by and cancelled_at are set by the cancel, and only by it';
    END IF;
    -- Past valid_until a package is neither approved nor marked sent (a missing time counts as
    -- expired).
    IF moved AND NEW.state IN ('approved', 'sent')
        AND coalesce((NEW.fields::jsonb ->> 'valid_until_unix_s')::bigint, 0)
            < floor(extract(epoch FROM clock_timestamp())) THEN
        RAISE EXCEPTION 'an expired package cannot be approved or marked sent';
    END IF;
    -- No account that may be held by the author's holder approves: the two chains are
    -- disjoint, and both are recorded.
    IF approving AND (
        NEW.approved_by = NEW.created_by
        OR NOT EXISTS (SELECT 1 FROM user_lineage WHERE user_id = NEW.approved_by AND depth = 0)
        OR NOT EXISTS (SELECT 1 FROM user_lineage WHERE user_id = NEW.created_by AND depth = 0)
        OR EXISTS (
            SELECT 1 FROM user_lineage a JOIN user_lineage b ON b.ancestor_id = a.ancestor_id
            WHERE a.user_id = NEW.created_by AND b.user_id = NEW.approved_by)) THEN
        RAISE EXCEPTION 'two-person rule: the approver and the author may be one person (one account created the other, or both descend from one creator)';
    END IF;
    RETURN NEW;
END;
$$;
CREATE TRIGGER uplinks_guard BEFORE UPDATE ON uplinks
FOR EACH ROW EXECUTE FUNCTION uplinks_guard();

-- A package is stored as a draft. Only a copy into a new database (`magops db copy`, which
-- writes the packages before any audit entry) stores one further on.
CREATE FUNCTION uplinks_stored_as_draft() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF (NEW.state <> 'draft' OR NEW.approved_by IS NOT NULL OR NEW.approved_at IS NOT NULL
            OR NEW.sent_by IS NOT NULL OR NEW.sent_at IS NOT NULL
            OR NEW.cancelled_by IS NOT NULL OR NEW.cancelled_at IS NOT NULL)
        AND EXISTS (SELECT 1 FROM audit) THEN
        RAISE EXCEPTION 'a package is stored as a draft';
    END IF;
    RETURN NEW;
END;
$$;
CREATE TRIGGER uplinks_stored_as_draft BEFORE INSERT ON uplinks
FOR EACH ROW EXECUTE FUNCTION uplinks_stored_as_draft();

-- An audit entry is dated now: its time is RFC 3339 UTC with milliseconds, and it is refused
-- when it is both older than a few seconds and earlier than the latest entry.
CREATE FUNCTION audit_dated_now() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
    latest text;
BEGIN
    IF NEW.at !~ '^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}\.\d{3}Z$' THEN
        RAISE EXCEPTION 'an audit time is RFC 3339 UTC with milliseconds';
    END IF;
    SELECT at INTO latest FROM audit ORDER BY id DESC LIMIT 1;
    IF NEW.at::timestamptz < clock_timestamp() - interval '10 seconds'
        AND NEW.at::timestamptz < latest::timestamptz - interval '10 seconds' THEN
        RAISE EXCEPTION 'an audit entry cannot be dated before the entries already logged';
    END IF;
    RETURN NEW;
END;
$$;
CREATE TRIGGER audit_dated_now BEFORE INSERT ON audit
FOR EACH ROW EXECUTE FUNCTION audit_dated_now();
