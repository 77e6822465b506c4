-- Satellite callsigns are unique (security review F3: a twin satellite with the real one's
-- callsign had its packages addressed to the real satellite). A trigger rather than a unique
-- index: a database may already hold duplicates, which an index would fail on (and this
-- migration with it). Those stay as they are until edited; no new duplicate can be made. The
-- service checks first (409 naming `callsign`) inside its write lock (db::begin_write); this
-- holds for any other writer, as a unique violation.
CREATE FUNCTION satellites_callsign_unique() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    IF NEW.callsign IS NOT NULL
        AND (TG_OP = 'INSERT' OR NEW.callsign IS DISTINCT FROM OLD.callsign)
        AND EXISTS (SELECT 1 FROM satellites WHERE callsign = NEW.callsign AND id <> NEW.id)
    THEN
        RAISE EXCEPTION 'another satellite has this callsign' USING ERRCODE = 'unique_violation';
    END IF;
    RETURN NEW;
END;
$$;
CREATE TRIGGER satellites_callsign_unique BEFORE INSERT OR UPDATE OF callsign ON satellites
FOR EACH ROW EXECUTE FUNCTION satellites_callsign_unique();
