//! Housekeeping limits, the alarms they open, and the housekeeping axis of frames.
use super::{now, DbResult, Page, Pool, Tx};
use serde::Serialize;

/// A satellite's stored limit set (JSON text), who set it and when.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct LimitsRow {
    pub limits: String,
    pub updated_by: Option<i64>,
    pub updated_at: String,
}

/// The satellite's own limit set, if an admin set one.
pub async fn limits(pool: &Pool, satellite_id: i64) -> DbResult<Option<LimitsRow>> {
    sqlx::query_as(
        "SELECT limits, updated_by, updated_at FROM alarm_limits WHERE satellite_id = $1",
    )
    .bind(satellite_id)
    .fetch_optional(pool)
    .await
    .map_err(Into::into)
}

/// The same, in the caller's transaction (what intake checks against).
pub async fn limits_in(tx: &mut Tx<'_>, satellite_id: i64) -> DbResult<Option<String>> {
    sqlx::query_scalar("SELECT limits FROM alarm_limits WHERE satellite_id = $1")
        .bind(satellite_id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Replaces a satellite's limit set.
pub async fn set_limits(tx: &mut Tx<'_>, satellite_id: i64, limits: &str, by: i64) -> DbResult<()> {
    sqlx::query("INSERT INTO alarm_limits (satellite_id, limits, updated_by, updated_at) VALUES ($1, $2, $3, $4) ON CONFLICT (satellite_id) DO UPDATE SET limits = excluded.limits, updated_by = excluded.updated_by, updated_at = excluded.updated_at")
        .bind(satellite_id)
        .bind(limits)
        .bind(by)
        .bind(now())
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// Where and what one violation was.
#[derive(Debug, Clone)]
pub struct Seen<'a> {
    pub pass_id: i64,
    pub frame: i64,
    pub time_utc: Option<&'a str>,
    pub value: f64,
}

/// The open alarm of a satellite's field at a severity, if there is one.
pub async fn open_of(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    field: &str,
    severity: &str,
) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT id FROM alarms WHERE satellite_id = $1 AND field = $2 AND severity = $3 AND state = 'open'")
        .bind(satellite_id)
        .bind(field)
        .bind(severity)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Opens an alarm at its first violation: its id.
pub async fn open(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    field: &str,
    severity: &str,
    limit: &str,
    seen: &Seen<'_>,
) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO alarms (satellite_id, field, severity, state, limit_text, violations, first_pass_id, first_frame, first_utc, first_value, last_pass_id, last_frame, last_utc, last_value, opened_at) VALUES ($1, $2, $3, 'open', $4, 1, $5, $6, $7, CAST($8 AS DOUBLE PRECISION), $5, $6, $7, CAST($8 AS DOUBLE PRECISION), $9) RETURNING id")
        .bind(satellite_id)
        .bind(field)
        .bind(severity)
        .bind(limit)
        .bind(seen.pass_id)
        .bind(seen.frame)
        .bind(seen.time_utc)
        // As text: the `Any` driver and PostgreSQL disagree on a float's width otherwise.
        .bind(seen.value.to_string())
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Counts one more violation on an open alarm.
pub async fn count_on(tx: &mut Tx<'_>, id: i64, limit: &str, seen: &Seen<'_>) -> DbResult<()> {
    sqlx::query("UPDATE alarms SET violations = violations + 1, limit_text = $2, last_pass_id = $3, last_frame = $4, last_utc = $5, last_value = CAST($6 AS DOUBLE PRECISION) WHERE id = $1")
        .bind(id)
        .bind(limit)
        .bind(seen.pass_id)
        .bind(seen.frame)
        .bind(seen.time_utc)
        .bind(seen.value.to_string())
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// An alarm, with its satellite's name and who acknowledged it.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct AlarmRow {
    pub id: i64,
    pub satellite_id: i64,
    pub satellite: String,
    /// The decoded beacon field.
    pub field: String,
    /// `warning` or `critical`.
    pub severity: String,
    /// `open` or `acknowledged`.
    pub state: String,
    /// The limit broken, e.g. `7000 ≤ battery_voltage_mV ≤ 8400` or `uab_crit set`.
    pub limit: String,
    /// Frames that broke it while the alarm was open.
    pub violations: i64,
    pub first_pass_id: i64,
    pub first_frame: i64,
    /// The first violating frame's time (reception, else corrected on-board), when known.
    pub first_utc: Option<String>,
    pub first_value: f64,
    pub last_pass_id: i64,
    pub last_frame: i64,
    pub last_utc: Option<String>,
    pub last_value: f64,
    pub opened_at: String,
    pub acked_at: Option<String>,
    pub acked_by: Option<String>,
}

const ALARM_COLUMNS: &str = "a.id, a.satellite_id, s.name AS satellite, a.field, a.severity, a.state, a.limit_text AS \"limit\", a.violations, a.first_pass_id, a.first_frame, a.first_utc, a.first_value, a.last_pass_id, a.last_frame, a.last_utc, a.last_value, a.opened_at, a.acked_at, u.name AS acked_by FROM alarms a JOIN satellites s ON s.id = a.satellite_id LEFT JOIN users u ON u.id = a.acked_by";

/// What the alarm list is filtered by.
#[derive(Debug, Default)]
pub struct AlarmFilter<'a> {
    pub state: Option<&'a str>,
    pub severity: Option<&'a str>,
    pub satellite_id: Option<i64>,
}

/// A page of alarms, critical before warning, then newest first; `from`/`to` on when they
/// opened. The cursor is the last id given: the order within a severity is by id.
pub async fn list(pool: &Pool, f: &AlarmFilter<'_>, page: &Page) -> DbResult<Vec<AlarmRow>> {
    // Severity ranks as text: 'critical' < 'warning'. A cursor continues within its severity
    // and then through the other: (severity, id) of the last item, as `after` id only, looked
    // up here so that the cursor stays an id.
    let sql = format!(
        "SELECT {ALARM_COLUMNS} WHERE ($1 IS NULL OR a.state = $1) AND ($2 IS NULL OR a.severity = $2) AND ($3 = 0 OR a.satellite_id = $3) AND ($4 IS NULL OR a.opened_at >= $4) AND ($5 IS NULL OR a.opened_at < $5) AND ($6 = 0 OR (a.severity, -a.id) > (SELECT severity, -id FROM alarms WHERE id = $6)) ORDER BY a.severity, a.id DESC LIMIT $7"
    );
    sqlx::query_as(&sql)
        .bind(f.state)
        .bind(f.severity)
        .bind(f.satellite_id.unwrap_or(0))
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after.unwrap_or(0))
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// One alarm.
pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<AlarmRow>> {
    sqlx::query_as(&format!("SELECT {ALARM_COLUMNS} WHERE a.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// The state of an alarm in the caller's transaction, if it exists.
pub async fn state_in(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<(String, Option<String>)>> {
    sqlx::query_as("SELECT a.state, u.name FROM alarms a LEFT JOIN users u ON u.id = a.acked_by WHERE a.id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Acknowledges an open alarm; whether it was open.
pub async fn acknowledge(tx: &mut Tx<'_>, id: i64, by: i64) -> DbResult<bool> {
    let n = sqlx::query(
        "UPDATE alarms SET state = 'acknowledged', acked_at = $2, acked_by = $3 WHERE id = $1 AND state = 'open'",
    )
    .bind(id)
    .bind(now())
    .bind(by)
    .execute(&mut **tx)
    .await?
    .rows_affected();
    Ok(n == 1)
}

/// Open alarms by severity (both severities, 0 included), for `/metrics`.
pub async fn open_counts(pool: &Pool) -> DbResult<Vec<(String, i64)>> {
    let rows: Vec<(String, i64)> = sqlx::query_as(
        "SELECT severity, count(*) FROM alarms WHERE state = 'open' GROUP BY severity",
    )
    .fetch_all(pool)
    .await?;
    Ok(["critical", "warning"]
        .iter()
        .map(|s| {
            let n = rows.iter().find(|(r, _)| r == s).map_or(0, |(_, n)| *n);
            (s.to_string(), n)
        })
        .collect())
}

/// One frame on the housekeeping axis.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct HousekeepingRow {
    pub time_utc: String,
    pub pass_id: i64,
    pub idx: i64,
    pub kind: String,
    /// The decoded frame (JSON text).
    pub decoded: String,
}

/// Where a housekeeping page starts: after this (time, pass, frame).
pub type HousekeepingKey = (String, i64, i64);

/// A satellite's decoded frames in time order (ties by pass and frame), across its passes,
/// within `[from, to)` and after `after`: at most `limit` rows.
pub async fn housekeeping(
    pool: &Pool,
    satellite_id: i64,
    from: Option<&str>,
    to: Option<&str>,
    after: Option<&HousekeepingKey>,
    limit: i64,
) -> DbResult<Vec<HousekeepingRow>> {
    let (at, pass, idx) = after
        .map(|(t, p, i)| (Some(t.as_str()), *p, *i))
        .unwrap_or((None, 0, 0));
    sqlx::query_as("SELECT f.time_utc, f.pass_id, f.idx, f.kind, f.decoded FROM frames f JOIN passes p ON p.id = f.pass_id WHERE p.satellite_id = $1 AND f.time_utc IS NOT NULL AND f.decoded IS NOT NULL AND ($2 IS NULL OR f.time_utc >= $2) AND ($3 IS NULL OR f.time_utc < $3) AND ($4 IS NULL OR (f.time_utc, f.pass_id, f.idx) > ($4, $5, $6)) ORDER BY f.time_utc, f.pass_id, f.idx LIMIT $7")
        .bind(satellite_id)
        .bind(from)
        .bind(to)
        .bind(at)
        .bind(pass)
        .bind(idx)
        .bind(limit)
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
