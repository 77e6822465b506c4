//! Uplink packages and their state.
use super::{now, DbResult, Page, Tx};
use crate::db::Pool;
use crate::domain::uplinks::{Transition, UplinkState};

/// An uplink with the names of who built, approved and sent it.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct UplinkRow {
    pub id: i64,
    pub satellite_id: i64,
    pub run_id: i64,
    pub sequence: i64,
    pub state: UplinkState,
    pub package: Vec<u8>,
    pub station_call: String,
    pub satellite_call: String,
    /// The gain design's figures (JSON text), when the gains were the proposal.
    pub design: Option<String>,
    pub created_by: String,
    pub created_by_id: i64,
    pub created_at: String,
    pub approved_by: Option<String>,
    pub approved_at: Option<String>,
    pub sent_by: Option<String>,
    pub sent_at: Option<String>,
    pub cancelled_at: Option<String>,
}

const SELECT: &str = "SELECT u.id, u.satellite_id, u.run_id, u.sequence, u.state, u.package, u.station_call, u.satellite_call, u.design, c.name AS created_by, u.created_by AS created_by_id, u.created_at, a.name AS approved_by, u.approved_at, x.name AS sent_by, u.sent_at, u.cancelled_at
    FROM uplinks u JOIN users c ON c.id = u.created_by LEFT JOIN users a ON a.id = u.approved_by LEFT JOIN users x ON x.id = u.sent_by";

pub async fn by_id(pool: &Pool, id: i64) -> DbResult<Option<UplinkRow>> {
    sqlx::query_as(&format!("{SELECT} WHERE u.id = $1"))
        .bind(id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// A page of the satellite's uplinks, newest first, in `state` if given, created within the
/// page's time range (one query).
pub async fn list(
    pool: &Pool,
    satellite_id: i64,
    state: Option<UplinkState>,
    page: &Page,
) -> DbResult<Vec<UplinkRow>> {
    sqlx::query_as(&format!(
        "{SELECT} WHERE u.satellite_id = $1 AND ($2 IS NULL OR u.state = $2) AND ($3 IS NULL OR u.created_at >= $3) AND ($4 IS NULL OR u.created_at < $4) AND ($5 IS NULL OR u.id < $5) ORDER BY u.id DESC LIMIT $6"
    ))
    .bind(satellite_id)
    .bind(state)
    .bind(&page.from)
    .bind(&page.to)
    .bind(page.after)
    .bind(page.fetch())
    .fetch_all(pool)
    .await
    .map_err(Into::into)
}

/// What a new uplink row holds.
pub struct NewUplink<'a> {
    pub satellite_id: i64,
    pub run_id: i64,
    pub sequence: i64,
    /// The encoded fields (JSON text).
    pub fields: String,
    pub design: Option<String>,
    pub package: &'a [u8],
    pub station_call: &'a str,
    pub satellite_call: &'a str,
    pub created_by: i64,
}

pub async fn insert(tx: &mut Tx<'_>, u: &NewUplink<'_>) -> DbResult<i64> {
    sqlx::query_scalar("INSERT INTO uplinks (satellite_id, run_id, sequence, state, fields, design, package, station_call, satellite_call, created_by, created_at) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11) RETURNING id")
        .bind(u.satellite_id)
        .bind(u.run_id)
        .bind(u.sequence)
        .bind(UplinkState::Draft)
        .bind(&u.fields)
        .bind(&u.design)
        .bind(u.package)
        .bind(u.station_call)
        .bind(u.satellite_call)
        .bind(u.created_by)
        .bind(now())
        .fetch_one(&mut **tx)
        .await
        .map_err(Into::into)
}

/// The state, author, satellite and bytes of an uplink.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct StateRow {
    pub state: UplinkState,
    pub created_by: i64,
    pub satellite_id: i64,
    pub package: Vec<u8>,
}

pub async fn state(tx: &mut Tx<'_>, id: i64) -> DbResult<Option<StateRow>> {
    sqlx::query_as("SELECT state, created_by, satellite_id, package FROM uplinks WHERE id = $1")
        .bind(id)
        .fetch_optional(&mut **tx)
        .await
        .map_err(Into::into)
}

/// Moves an uplink from `from` to the transition's state, recording who and when; whether a
/// row was changed.
pub async fn set_state(
    tx: &mut Tx<'_>,
    id: i64,
    t: Transition,
    from: UplinkState,
    user_id: i64,
) -> DbResult<bool> {
    let (who, when) = match t {
        Transition::Approve => ("approved_by", "approved_at"),
        Transition::Send => ("sent_by", "sent_at"),
        Transition::Cancel => ("cancelled_by", "cancelled_at"),
    };
    let done = sqlx::query(&format!(
        "UPDATE uplinks SET state = $1, {who} = $2, {when} = $3 WHERE id = $4 AND state = $5"
    ))
    .bind(t.to())
    .bind(user_id)
    .bind(now())
    .bind(id)
    .bind(from)
    .execute(&mut **tx)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// One entry of a satellite's on-board history.
#[derive(Debug, Clone, serde::Serialize, sqlx::FromRow)]
pub struct OnboardRow {
    pub id: i64,
    pub uplink_id: i64,
    /// The values the package set (JSON text as stored).
    #[serde(skip)]
    pub fields: String,
    pub set_by: Option<String>,
    pub set_at: String,
}

/// Records what a sent package put on board, and the satellite's current gains.
pub async fn record_onboard(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    uplink_id: i64,
    fields: &serde_json::Value,
    user_id: i64,
) -> DbResult<()> {
    sqlx::query("INSERT INTO onboard (satellite_id, uplink_id, fields, set_by, set_at) VALUES ($1, $2, $3, $4, $5)")
        .bind(satellite_id)
        .bind(uplink_id)
        .bind(fields.to_string())
        .bind(user_id)
        .bind(now())
        .execute(&mut **tx)
        .await?;
    let gains = serde_json::json!({"k_omega": fields["k_omega"], "k_a": fields["k_a"]});
    sqlx::query("UPDATE satellites SET gains = $1 WHERE id = $2")
        .bind(gains.to_string())
        .bind(satellite_id)
        .execute(&mut **tx)
        .await?;
    Ok(())
}

/// A satellite's on-board history, newest first.
pub async fn onboard(pool: &Pool, satellite_id: i64) -> DbResult<Vec<OnboardRow>> {
    onboard_page(pool, satellite_id, &Page::first(200)).await
}

/// A page of the on-board history, newest first; `from`/`to` on when each was set.
pub async fn onboard_page(
    pool: &Pool,
    satellite_id: i64,
    page: &Page,
) -> DbResult<Vec<OnboardRow>> {
    sqlx::query_as("SELECT o.id, o.uplink_id, o.fields, u.name AS set_by, o.set_at FROM onboard o LEFT JOIN users u ON u.id = o.set_by WHERE o.satellite_id = $1 AND ($2 IS NULL OR o.set_at >= $2) AND ($3 IS NULL OR o.set_at < $3) AND ($4 IS NULL OR o.id < $4) ORDER BY o.id DESC LIMIT $5")
        .bind(satellite_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}
