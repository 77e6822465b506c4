-- Failed logins and enrolments per client in a fixed window, in the database so that every
-- instance throttles the same client alike.
CREATE TABLE login_failures (
    client        TEXT PRIMARY KEY,
    window_start  TEXT NOT NULL,
    failures      BIGINT NOT NULL
);
CREATE INDEX login_failures_by_window ON login_failures (window_start);
