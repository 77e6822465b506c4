-- Frames taken live over SiDS (the Simple Downlink Share Convention of SatNOGS and
-- gr-satellites): a pass stays open while frames keep coming (`live_until`, 10 minutes after
-- the last frame's time); each station's reception of a frame is kept, the frame once.
ALTER TABLE passes ADD COLUMN live_until TEXT;
CREATE TABLE sids_receptions (
    id           INTEGER PRIMARY KEY,
    pass_id      INTEGER NOT NULL REFERENCES passes(id),
    frame_idx    INTEGER NOT NULL,
    source       TEXT NOT NULL,
    timestamp    TEXT NOT NULL,
    latitude     REAL,
    longitude    REAL,
    received_at  TEXT NOT NULL
);
CREATE INDEX sids_receptions_by_pass ON sids_receptions (pass_id, frame_idx);
CREATE INDEX passes_live ON passes (satellite_id, live_until);
