//! Live passes over SiDS: the queries of `app::live` (one function each), so that the use case
//! reads as its rules. Times are the one fixed-width RFC 3339 form, so text order is time order.
use super::{DbResult, Pool, Tx};

/// Stations whose name matches `name` by SQL's `lower()` (ASCII only; the caller compares in
/// full): (id, name), by id.
pub async fn stations_named(pool: &Pool, name: &str) -> DbResult<Vec<(i64, String)>> {
    sqlx::query_as("SELECT id, name FROM stations WHERE lower(name) = lower($1) ORDER BY id")
        .bind(name)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The satellite with this NORAD id.
pub async fn satellite_of_norad(tx: &mut Tx<'_>, norad_id: i64) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT id FROM satellites WHERE norad_id = $1")
        .bind(norad_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The first frame of the pass with these bytes first received within `[from, to]`: (index,
/// kind).
pub async fn same_frame(
    tx: &mut Tx<'_>,
    pass: i64,
    raw: &[u8],
    from: &str,
    to: &str,
) -> DbResult<Option<(i64, String)>> {
    sqlx::query_as(
        "SELECT idx, kind FROM frames WHERE pass_id = $1 AND raw = $2 AND received_utc >= $3 AND received_utc <= $4 ORDER BY idx LIMIT 1",
    )
    .bind(pass)
    .bind(raw)
    .bind(from)
    .bind(to)
    .fetch_optional(&mut **tx)
    .await
    .map_err(Into::into)
}

/// Frames the pass holds (the next frame's index).
pub async fn frame_count(tx: &mut Tx<'_>, pass: i64) -> DbResult<i64> {
    sqlx::query_scalar("SELECT count(*) FROM frames WHERE pass_id = $1")
        .bind(pass)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// One station's report of one frame.
pub struct Reception<'a> {
    pub pass: i64,
    pub frame: i64,
    pub source: &'a str,
    pub timestamp: &'a str,
    pub latitude: Option<f64>,
    pub longitude: Option<f64>,
    pub received_at: &'a str,
    pub station: Option<i64>,
}

pub async fn insert_reception(tx: &mut Tx<'_>, r: &Reception<'_>) -> DbResult<()> {
    // The coordinates go as text: the `Any` driver binds a missing f64 as a 4-byte float, and
    // PostgreSQL would then refuse a later 8-byte one on the same prepared statement.
    sqlx::query("INSERT INTO sids_receptions (pass_id, frame_idx, source, timestamp, latitude, longitude, received_at, station_id) VALUES ($1, $2, $3, $4, CAST($5 AS DOUBLE PRECISION), CAST($6 AS DOUBLE PRECISION), $7, $8)")
        .bind(r.pass)
        .bind(r.frame)
        .bind(r.source)
        .bind(r.timestamp)
        .bind(r.latitude.map(|v| v.to_string()))
        .bind(r.longitude.map(|v| v.to_string()))
        .bind(r.received_at)
        .bind(r.station)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// The station's receptions taken after `since`: (count, the oldest's time).
pub async fn receptions_since(
    tx: &mut Tx<'_>,
    station: i64,
    since: &str,
) -> DbResult<(i64, Option<String>)> {
    sqlx::query_as(
        "SELECT count(*), min(received_at) FROM sids_receptions WHERE station_id = $1 AND received_at > $2",
    )
    .bind(station)
    .bind(since)
    .fetch_one(&mut **tx)
    .await
    .map_err(Into::into)
}

/// The satellite's live passes a station posted frames to: (count, the first to close).
pub async fn open_passes_of_station(
    tx: &mut Tx<'_>,
    sat: i64,
    station: i64,
) -> DbResult<(i64, Option<String>)> {
    sqlx::query_as("SELECT count(*), min(p.live_until) FROM passes p WHERE p.satellite_id = $1 AND p.format = 'sids' AND p.live_until IS NOT NULL AND EXISTS (SELECT 1 FROM sids_receptions r WHERE r.pass_id = p.id AND r.station_id = $2)")
        .bind(sat)
        .bind(station)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The satellite's live passes a user opened: (count, the first to close).
pub async fn open_passes_of_user(
    tx: &mut Tx<'_>,
    sat: i64,
    user: i64,
) -> DbResult<(i64, Option<String>)> {
    sqlx::query_as("SELECT count(*), min(live_until) FROM passes WHERE satellite_id = $1 AND format = 'sids' AND live_until IS NOT NULL AND created_by = $2")
        .bind(sat)
        .bind(user)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The newest live pass of the satellite whose frames reach into `[from, until]` and that
/// stays within `[earliest, latest]`.
pub async fn open_pass_near(
    tx: &mut Tx<'_>,
    sat: i64,
    (from, until): (&str, &str),
    (earliest, latest): (&str, &str),
) -> DbResult<Option<(i64, String)>> {
    sqlx::query_as("SELECT id, created_at FROM passes WHERE satellite_id = $1 AND format = 'sids' AND live_until IS NOT NULL AND end_utc >= $2 AND start_utc <= $3 AND start_utc >= $4 AND end_utc <= $5 ORDER BY id DESC LIMIT 1")
        .bind(sat)
        .bind(from)
        .bind(until)
        .bind(earliest)
        .bind(latest)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Widens a live pass to a frame at `at` and keeps it open until at least `until`.
pub async fn extend_pass(tx: &mut Tx<'_>, id: i64, at: &str, until: &str) -> DbResult<()> {
    sqlx::query("UPDATE passes SET start_utc = CASE WHEN start_utc <= $1 THEN start_utc ELSE $1 END, end_utc = CASE WHEN end_utc >= $1 THEN end_utc ELSE $1 END, live_until = CASE WHEN live_until >= $2 THEN live_until ELSE $2 END WHERE id = $3")
        .bind(at)
        .bind(until)
        .bind(id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// A new live pass of one frame at `at`, open until `until`: its id.
pub async fn insert_pass(
    tx: &mut Tx<'_>,
    sat: i64,
    at: &str,
    user: i64,
    until: &str,
) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO passes (satellite_id, format, start_utc, end_utc, samples, has_gyro, has_dipole, extra_columns, created_by, created_at, live_until) VALUES ($1, 'sids', $2, $3, 0, 0, 0, '[]', $4, $5, $6) RETURNING id")
        .bind(sat)
        .bind(at)
        .bind(at)
        .bind(user)
        .bind(super::now())
        .bind(until)
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Live passes due to close at `now`: (id, who opened it).
pub async fn due(pool: &Pool, now: &str) -> DbResult<Vec<(i64, Option<i64>)>> {
    sqlx::query_as(
        "SELECT id, created_by FROM passes WHERE live_until IS NOT NULL AND live_until < $1",
    )
    .bind(now)
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// A pass's frames in order, each with its earliest reception time over the stations that
/// heard it.
pub async fn frames_first_heard(
    pool: &Pool,
    pass: i64,
) -> DbResult<Vec<(Vec<u8>, Option<String>)>> {
    sqlx::query_as(
        "SELECT f.raw, coalesce((SELECT min(r.timestamp) FROM sids_receptions r WHERE r.pass_id = f.pass_id AND r.frame_idx = f.idx), f.received_utc) FROM frames f WHERE f.pass_id = $1 ORDER BY f.idx",
    )
    .bind(pass)
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// The station whose report opened the pass, if a station's did.
pub async fn opener_station(pool: &Pool, pass: i64) -> DbResult<Option<i64>> {
    let s: Option<Option<i64>> = sqlx::query_scalar(
        "SELECT station_id FROM sids_receptions WHERE pass_id = $1 ORDER BY id LIMIT 1",
    )
    .bind(pass)
    .fetch_optional(pool)
    .await?;
    Ok(s.flatten())
}

/// Whether the pass is still live and due at `now` (in the closing transaction).
pub async fn still_due(tx: &mut Tx<'_>, pass: i64, now: &str) -> DbResult<bool> {
    let id: Option<i64> = sqlx::query_scalar(
        "SELECT id FROM passes WHERE id = $1 AND live_until IS NOT NULL AND live_until < $2",
    )
    .bind(pass)
    .bind(now)
    .fetch_optional(&mut **tx)
    .await?;
    Ok(id.is_some())
}

/// Closes a live pass with its samples' count, gyro flag and span (`None` keeps the frames').
pub async fn close(
    tx: &mut Tx<'_>,
    pass: i64,
    samples: i64,
    has_gyro: bool,
    span: (Option<String>, Option<String>),
) -> DbResult<()> {
    sqlx::query("UPDATE passes SET live_until = NULL, samples = $1, has_gyro = $2, start_utc = coalesce($3, start_utc), end_utc = coalesce($4, end_utc) WHERE id = $5")
        .bind(samples)
        .bind(i64::from(has_gyro))
        .bind(span.0)
        .bind(span.1)
        .bind(pass)
        .execute(&mut **tx)
        .await?;
    Ok(())
}
