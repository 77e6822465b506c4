-- Satellite callsigns are unique (security review F3: a twin satellite with the real one's
-- callsign had its packages addressed to the real satellite). Triggers rather than a unique
-- index: a database may already hold duplicates, which an index would fail on (and this
-- migration with it). Those stay as they are until edited; no new duplicate can be made. The
-- service checks first (409 naming `callsign`); these hold for any other writer of the file.
CREATE TRIGGER satellites_callsign_unique_insert BEFORE INSERT ON satellites
WHEN NEW.callsign IS NOT NULL
    AND EXISTS (SELECT 1 FROM satellites WHERE callsign = NEW.callsign)
BEGIN
    SELECT RAISE(ABORT, 'another satellite has this callsign');
END;

CREATE TRIGGER satellites_callsign_unique_update BEFORE UPDATE OF callsign ON satellites
WHEN NEW.callsign IS NOT NULL
    AND NEW.callsign IS NOT OLD.callsign
    AND EXISTS (SELECT 1 FROM satellites WHERE callsign = NEW.callsign AND id <> NEW.id)
BEGIN
    SELECT RAISE(ABORT, 'another satellite has this callsign');
END;
