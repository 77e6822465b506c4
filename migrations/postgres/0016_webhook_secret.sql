-- Every webhook delivery is signed (HMAC-SHA256 over "timestamp.body") with a secret set with
-- the URL and shown only once; a webhook set before this gets a random one (set it again to
-- learn a secret). `events`: a JSON array of the event kinds delivered; NULL delivers every kind.
ALTER TABLE webhook ADD COLUMN secret TEXT;
ALTER TABLE webhook ADD COLUMN events TEXT;
UPDATE webhook SET secret = 'mgw_' || replace(gen_random_uuid()::text || gen_random_uuid()::text, '-', '') WHERE secret IS NULL;

-- SiDS receptions name the station whose token posted them (NULL: an operator posted).
ALTER TABLE sids_receptions ADD COLUMN station_id BIGINT REFERENCES stations(id);
CREATE INDEX sids_receptions_by_station ON sids_receptions (station_id, received_at);
