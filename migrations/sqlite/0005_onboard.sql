-- What is on board: each package marked sent sets the satellite's on-board gains and bias
-- parameters; the history is kept (append-only).
CREATE TABLE onboard (
    id            INTEGER PRIMARY KEY,
    satellite_id  INTEGER NOT NULL REFERENCES satellites(id),
    uplink_id     INTEGER NOT NULL REFERENCES uplinks(id),
    fields        TEXT NOT NULL,          -- JSON: k_omega, k_a, mag_bias_nT, gyro_bias_dps, validity
    set_by        INTEGER REFERENCES users(id),
    set_at        TEXT NOT NULL
);
CREATE INDEX onboard_by_satellite ON onboard (satellite_id, id);

CREATE TRIGGER onboard_append_only_update BEFORE UPDATE ON onboard
BEGIN
    SELECT RAISE(ABORT, 'the on-board history is append-only');
END;

CREATE TRIGGER onboard_append_only_delete BEFORE DELETE ON onboard
BEGIN
    SELECT RAISE(ABORT, 'the on-board history is append-only');
END;
