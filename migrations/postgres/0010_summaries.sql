-- A finished run's result without its time series (about 12 KB of the 2.4 MB document),
-- stored beside it when the run succeeds, so that `GET /runs/{id}` reads only that.
ALTER TABLE runs ADD COLUMN summary TEXT;
