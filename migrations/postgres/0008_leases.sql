-- Several instances share the queue: a claimed run holds a lease (its instance and until when)
-- that the instance renews while the run works; a run whose lease expired (its instance died)
-- goes back to the queue, or fails after too many attempts. Start-up no longer requeues.
ALTER TABLE runs ADD COLUMN lease_owner TEXT;
ALTER TABLE runs ADD COLUMN lease_until TEXT;
CREATE INDEX runs_by_lease ON runs (status, lease_until);
