-- A per-station token may only post SiDS telemetry, as that station: it names its station.
ALTER TABLE tokens ADD COLUMN station_id INTEGER REFERENCES stations(id);
