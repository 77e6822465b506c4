-- MagOps schema. Times are RFC 3339 UTC text; JSON documents are text.
CREATE TABLE users (
    id          INTEGER PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    role        TEXT NOT NULL CHECK (role IN ('viewer', 'operator', 'approver', 'admin')),
    created_at  TEXT NOT NULL
);

-- API tokens, stored only as SHA-256 hashes.
CREATE TABLE tokens (
    id          INTEGER PRIMARY KEY,
    user_id     INTEGER NOT NULL REFERENCES users(id),
    hash        TEXT NOT NULL UNIQUE,
    created_at  TEXT NOT NULL,
    revoked_at  TEXT
);

-- Browser sessions (cookie value hashed like tokens).
CREATE TABLE sessions (
    hash        TEXT PRIMARY KEY,
    user_id     INTEGER NOT NULL REFERENCES users(id),
    created_at  TEXT NOT NULL,
    expires_at  TEXT NOT NULL
);

CREATE TABLE satellites (
    id          INTEGER PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    norad_id    INTEGER UNIQUE,
    callsign    TEXT,
    params      TEXT NOT NULL,          -- SAT.json: inertia_kgm2, dipole_max_Am2, noise, …
    gains       TEXT,                   -- current {"k_omega", "k_a"}
    created_at  TEXT NOT NULL
);

CREATE TABLE tles (
    id           INTEGER PRIMARY KEY,
    satellite_id INTEGER NOT NULL REFERENCES satellites(id),
    name         TEXT,
    line1        TEXT NOT NULL,
    line2        TEXT NOT NULL,
    epoch_utc    TEXT NOT NULL,
    created_at   TEXT NOT NULL,
    UNIQUE (satellite_id, line1, line2)
);
CREATE INDEX tles_by_satellite ON tles (satellite_id, epoch_utc);

CREATE TABLE stations (
    id                 INTEGER PRIMARY KEY,
    name               TEXT NOT NULL UNIQUE,
    lat_deg            REAL NOT NULL,
    lon_deg            REAL NOT NULL,
    alt_m              REAL NOT NULL,
    min_elevation_deg  REAL NOT NULL,
    callsign           TEXT,
    created_at         TEXT NOT NULL
);

CREATE TABLE passes (
    id            INTEGER PRIMARY KEY,
    satellite_id  INTEGER NOT NULL REFERENCES satellites(id),
    station_id    INTEGER REFERENCES stations(id),
    format        TEXT NOT NULL,         -- csv | json | ax25-hex | kiss | satnogs
    start_utc     TEXT,
    end_utc       TEXT,
    samples       INTEGER NOT NULL,
    has_gyro      INTEGER NOT NULL,
    has_dipole    INTEGER NOT NULL,
    extra_columns TEXT NOT NULL,         -- JSON array
    created_by    INTEGER REFERENCES users(id),
    created_at    TEXT NOT NULL
);
CREATE INDEX passes_by_satellite ON passes (satellite_id, start_utc);

-- The upload exactly as received.
CREATE TABLE uploads (
    pass_id       INTEGER PRIMARY KEY REFERENCES passes(id),
    content_type  TEXT NOT NULL,
    sha256        TEXT NOT NULL,
    body          BLOB NOT NULL
);

CREATE TABLE samples (
    pass_id     INTEGER NOT NULL REFERENCES passes(id),
    idx         INTEGER NOT NULL,
    time_utc    TEXT NOT NULL,
    mag_x_nt    REAL, mag_y_nt REAL, mag_z_nt REAL,
    gyro_x_dps  REAL, gyro_y_dps REAL, gyro_z_dps REAL,
    dipole_x_am2 REAL, dipole_y_am2 REAL, dipole_z_am2 REAL,
    extra       TEXT,                     -- JSON array of the unknown columns' cells
    PRIMARY KEY (pass_id, idx)
) WITHOUT ROWID;

-- Every frame of a raw-frame upload, with what it decoded to (or why it did not).
CREATE TABLE frames (
    pass_id       INTEGER NOT NULL REFERENCES passes(id),
    idx           INTEGER NOT NULL,
    received_utc  TEXT,
    kind          TEXT NOT NULL,          -- extended_beacon | all_zero_sensors | beacon | error
    error         TEXT,
    decoded       TEXT,                   -- JSON
    raw           BLOB NOT NULL,
    PRIMARY KEY (pass_id, idx)
) WITHOUT ROWID;

-- The durable job queue: a run is claimed by setting it running; a restart requeues those
-- that were running when the process died.
CREATE TABLE runs (
    id                 INTEGER PRIMARY KEY,
    pass_id            INTEGER NOT NULL REFERENCES passes(id),
    tle_id             INTEGER NOT NULL REFERENCES tles(id),
    status             TEXT NOT NULL CHECK (status IN ('queued', 'running', 'succeeded', 'failed')),
    params             TEXT NOT NULL,     -- satellite parameters and estimator options used
    estimator_version  TEXT NOT NULL,
    progress           REAL NOT NULL DEFAULT 0,
    attempts           INTEGER NOT NULL DEFAULT 0,
    error              TEXT,
    result             TEXT,
    requested_by       INTEGER REFERENCES users(id),
    created_at         TEXT NOT NULL,
    started_at         TEXT,
    finished_at        TEXT
);
CREATE INDEX runs_by_status ON runs (status, id);
CREATE INDEX runs_by_pass ON runs (pass_id, id);

CREATE TABLE audit (
    id        INTEGER PRIMARY KEY,
    at        TEXT NOT NULL,
    user_id   INTEGER REFERENCES users(id),
    action    TEXT NOT NULL,
    object    TEXT NOT NULL,
    detail    TEXT
);
