-- OMM mean elements kept as they came (issue 25): `omm` holds the element set as OMM JSON
-- (CelesTrak's keywords, full precision) when it came as OMM, and the orbit is propagated from
-- it. `line1`/`line2` are the elements in the TLE layout where they fit it, NULL where they do
-- not (NORAD 100000 and up). `omm_sha256` keys the OMM of rows without lines (NULLs never
-- collide in the UNIQUE of the lines).
ALTER TABLE tles ALTER COLUMN line1 DROP NOT NULL;
ALTER TABLE tles ALTER COLUMN line2 DROP NOT NULL;
ALTER TABLE tles ADD COLUMN omm TEXT;
ALTER TABLE tles ADD COLUMN omm_sha256 TEXT;
ALTER TABLE tles ADD CONSTRAINT tles_satellite_id_omm_sha256_key UNIQUE (satellite_id, omm_sha256);
ALTER TABLE tles ADD CONSTRAINT tles_lines_or_omm CHECK ((line1 IS NULL) = (line2 IS NULL) AND (line1 IS NOT NULL OR omm IS NOT NULL));

-- The TLE feed (one per mission): a URL with `{norad}`, fetched for every satellite with a
-- NORAD id every --tle-fetch-hours; `next_fetch_at` is claimed by the instance that fetches.
CREATE TABLE tle_source (
    id            BIGINT PRIMARY KEY CHECK (id = 1),
    url           TEXT NOT NULL,
    set_by        BIGINT REFERENCES users(id),
    set_at        TEXT NOT NULL,
    next_fetch_at TEXT,
    last_fetch_at TEXT
);
