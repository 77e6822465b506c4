-- OMM mean elements kept as they came (issue 25): `omm` holds the element set as OMM JSON
-- (CelesTrak's keywords, full precision) when it came as OMM, and the orbit is propagated from
-- it. `line1`/`line2` are the elements in the TLE layout where they fit it (a pasted TLE, or
-- an OMM with a five-digit catalogue number), NULL where they do not (NORAD 100000 and up):
-- so they may be NULL now, which SQLite allows only in a rebuilt table. `omm_sha256` keys the
-- OMM of rows without lines (NULLs never collide in the UNIQUE of the lines).
--
-- runs.tle_id refers to tles: the foreign keys are checked at commit (defer_foreign_keys,
-- reset at the end of the transaction), when every row is back under its id.
PRAGMA defer_foreign_keys = ON;
CREATE TABLE tles_0018 AS SELECT id, satellite_id, name, line1, line2, epoch_utc, created_at FROM tles;
DROP TABLE tles;
CREATE TABLE tles (
    id           INTEGER PRIMARY KEY,
    satellite_id INTEGER NOT NULL REFERENCES satellites(id),
    name         TEXT,
    line1        TEXT,
    line2        TEXT,
    epoch_utc    TEXT NOT NULL,
    created_at   TEXT NOT NULL,
    omm          TEXT,
    omm_sha256   TEXT,
    UNIQUE (satellite_id, line1, line2),
    UNIQUE (satellite_id, omm_sha256),
    CONSTRAINT tles_lines_or_omm CHECK ((line1 IS NULL) = (line2 IS NULL) AND (line1 IS NOT NULL OR omm IS NOT NULL))
);
INSERT INTO tles (id, satellite_id, name, line1, line2, epoch_utc, created_at)
    SELECT id, satellite_id, name, line1, line2, epoch_utc, created_at FROM tles_0018;
DROP TABLE tles_0018;
CREATE INDEX tles_by_satellite ON tles (satellite_id, epoch_utc);

-- The TLE feed (one per mission): a URL with `{norad}`, fetched for every satellite with a
-- NORAD id every --tle-fetch-hours; `next_fetch_at` is claimed by the instance that fetches
-- (an UPDATE that only one instance wins), so that several instances fetch once.
CREATE TABLE tle_source (
    id            INTEGER PRIMARY KEY CHECK (id = 1),
    url           TEXT NOT NULL,
    set_by        INTEGER REFERENCES users(id),
    set_at        TEXT NOT NULL,
    next_fetch_at TEXT,
    last_fetch_at TEXT
);
