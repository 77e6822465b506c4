//! Users, their tokens, enrolment codes and dashboard sessions (secrets are stored only as
//! SHA-256). A token is valid while it is neither revoked nor expired and its user is not
//! disabled; a session is valid while its own expiry and its token are.
use super::{audit, begin_write, hash_secret, new_secret, now, DbResult, Page, Role, Tx};
use crate::db::Pool;
use crate::domain::uplinks::Holder;
use serde::Serialize;

/// The authenticated caller.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct User {
    pub id: i64,
    pub name: String,
    pub role: Role,
}

/// A user as listed.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct UserRow {
    pub id: i64,
    pub name: String,
    pub role: Role,
    pub created_at: String,
    /// Who created the user (none for `magops token create`).
    pub created_by: Option<String>,
    /// The root account (made on the host) the user descends from, itself for a root: the
    /// two-person rule needs author and approver under two different roots.
    pub root: Option<String>,
    pub disabled_at: Option<String>,
}

/// A token as listed (never its secret).
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct TokenRow {
    pub id: i64,
    pub user_id: i64,
    pub label: Option<String>,
    pub created_at: String,
    pub expires_at: Option<String>,
    pub revoked_at: Option<String>,
    /// The station a per-station token posts SiDS telemetry for (it may do nothing else).
    pub station_id: Option<i64>,
}

fn in_days(days: u32) -> String {
    estimator::time::format_utc(&(chrono::Utc::now() + chrono::Duration::days(days.into())))
}

/// Issues a new token for a user, valid for `days`.
async fn issue_token(
    tx: &mut Tx<'_>,
    user_id: i64,
    label: Option<&str>,
    days: u32,
) -> DbResult<String> {
    let token = new_secret("mgo_")?;
    sqlx::query(
        "INSERT INTO tokens (user_id, hash, created_at, expires_at, label) VALUES ($1, $2, $3, $4, $5)",
    )
    .bind(user_id)
    .bind(hash_secret(&token))
    .bind(now())
    .bind(in_days(days))
    .bind(label)
    .execute(&mut **tx)
    .await?;
    Ok(token)
}

/// Creates a new user (the name must be new) with a token valid for `days`: the first admin and
/// scripts (`magops token create`, the demo seed). Nobody created it: it is a root, and the
/// accounts it creates descend from it (the two-person rule needs author and approver under
/// two roots).
pub async fn create_token(
    pool: &Pool,
    name: &str,
    role: Role,
    days: u32,
) -> DbResult<(User, String)> {
    let mut tx = begin_write(pool).await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO users (name, role, created_at) VALUES ($1, $2, $3) RETURNING id",
    )
    .bind(name)
    .bind(role)
    .bind(now())
    .fetch_one(&mut *tx)
    .await?;
    let token = issue_token(&mut tx, id, Some("command line"), days).await?;
    audit(
        &mut tx,
        Some(id),
        "token.create",
        &format!("user/{id}"),
        None,
    )
    .await?;
    tx.commit().await?;
    let user = User {
        id,
        name: name.into(),
        role,
    };
    Ok((user, token))
}

/// Creates a new user on behalf of `by` and a one-time enrolment code valid for `hours`, which
/// the user exchanges for its own token ([`enrol`]). The admin never holds the user's token.
pub async fn create_user(
    pool: &Pool,
    by: i64,
    name: &str,
    role: Role,
    hours: u32,
) -> DbResult<(User, String, String)> {
    let mut tx = begin_write(pool).await?;
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO users (name, role, created_at, created_by) VALUES ($1, $2, $3, $4) RETURNING id",
    )
    .bind(name)
    .bind(role)
    .bind(now())
    .bind(by)
    .fetch_one(&mut *tx)
    .await?;
    let code = new_secret("mge_")?;
    let expires =
        estimator::time::format_utc(&(chrono::Utc::now() + chrono::Duration::hours(hours.into())));
    sqlx::query("INSERT INTO enrolments (user_id, hash, created_by, created_at, expires_at) VALUES ($1, $2, $3, $4, $5)")
        .bind(id)
        .bind(hash_secret(&code))
        .bind(by)
        .bind(now())
        .bind(&expires)
        .execute(&mut *tx)
        .await?;
    let detail = format!("{name} as {}", role.as_str());
    audit(
        &mut tx,
        Some(by),
        "user.create",
        &format!("user/{id}"),
        Some(&detail),
    )
    .await?;
    tx.commit().await?;
    let user = User {
        id,
        name: name.into(),
        role,
    };
    Ok((user, code, expires))
}

/// Exchanges an unused, unexpired enrolment code for the user's first token (valid `days`);
/// `None` for a code that is not valid. The code is spent either way it is used.
pub async fn enrol(
    pool: &Pool,
    code: &str,
    label: Option<&str>,
    days: u32,
) -> DbResult<Option<(User, String)>> {
    let mut tx = begin_write(pool).await?;
    let user: Option<User> = sqlx::query_as("UPDATE enrolments SET used_at = $1 WHERE hash = $2 AND used_at IS NULL AND expires_at > $1 AND user_id IN (SELECT id FROM users WHERE disabled_at IS NULL) RETURNING user_id AS id, (SELECT name FROM users WHERE id = user_id) AS name, (SELECT role FROM users WHERE id = user_id) AS role")
        .bind(now())
        .bind(hash_secret(code))
        .fetch_optional(&mut *tx)
        .await?;
    let Some(user) = user else {
        return Ok(None);
    };
    let token = issue_token(&mut tx, user.id, label, days).await?;
    audit(
        &mut tx,
        Some(user.id),
        "token.enrol",
        &format!("user/{}", user.id),
        None,
    )
    .await?;
    tx.commit().await?;
    Ok(Some((user, token)))
}

/// A valid per-station token: the user who issued it, and its station (id, callsign).
#[derive(Debug, Clone)]
pub struct StationToken {
    pub user: User,
    pub station_id: i64,
    pub station_callsign: Option<String>,
}

/// A valid bearer token of either kind: its user (for a station token, the issuer), and its
/// station when it is a station's.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Bearer {
    #[sqlx(flatten)]
    pub user: User,
    pub token_id: i64,
    pub station_id: Option<i64>,
    pub station_callsign: Option<String>,
}

impl Bearer {
    /// The station token this is, if it is one.
    pub fn station(&self) -> Option<StationToken> {
        self.station_id.map(|station_id| StationToken {
            user: self.user.clone(),
            station_id,
            station_callsign: self.station_callsign.clone(),
        })
    }
}

/// The token behind a bearer secret, user's or station's, if it is valid (not revoked, not
/// expired, its user enabled): one query for every authenticated request.
pub async fn authenticate(pool: &Pool, token: &str) -> DbResult<Option<Bearer>> {
    sqlx::query_as("SELECT u.id, u.name, u.role, t.id AS token_id, t.station_id, st.callsign AS station_callsign FROM tokens t JOIN users u ON u.id = t.user_id LEFT JOIN stations st ON st.id = t.station_id WHERE t.hash = $1 AND t.revoked_at IS NULL AND (t.expires_at IS NULL OR t.expires_at > $2) AND u.disabled_at IS NULL")
        .bind(hash_secret(token))
        .bind(now())
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Issues a token for a station, owned by `by` (who may revoke it), that may only post SiDS
/// telemetry as that station; its id, secret and expiry. A label with a control character is
/// refused (422 naming `label`): labels are listed on the dashboard and in exports as written.
pub async fn issue_station_token(
    pool: &Pool,
    by: i64,
    station_id: i64,
    label: Option<&str>,
    days: u32,
) -> DbResult<(i64, String, String)> {
    let mut tx = begin_write(pool).await?;
    let token = new_secret("mgs_")?;
    let expires = in_days(days);
    let id: i64 = sqlx::query_scalar(
        "INSERT INTO tokens (user_id, hash, created_at, expires_at, label, station_id) VALUES ($1, $2, $3, $4, $5, $6) RETURNING id",
    )
    .bind(by)
    .bind(hash_secret(&token))
    .bind(now())
    .bind(&expires)
    .bind(label)
    .bind(station_id)
    .fetch_one(&mut *tx)
    .await?;
    audit(
        &mut tx,
        Some(by),
        "token.create",
        &format!("token/{id}"),
        Some(&format!("station/{station_id}")),
    )
    .await?;
    tx.commit().await?;
    Ok((id, token, expires))
}

/// The user behind a session cookie, if the session and its token are valid.
pub async fn user_by_session(pool: &Pool, cookie: &str) -> DbResult<Option<User>> {
    sqlx::query_as("SELECT u.id, u.name, u.role FROM sessions s JOIN tokens t ON t.id = s.token_id JOIN users u ON u.id = s.user_id WHERE s.hash = $1 AND s.expires_at > $2 AND t.revoked_at IS NULL AND (t.expires_at IS NULL OR t.expires_at > $2) AND u.disabled_at IS NULL AND t.station_id IS NULL")
        .bind(hash_secret(cookie))
        .bind(now())
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Opens a browser session standing for a token for `lifetime`; returns the cookie value.
pub async fn create_session(
    pool: &Pool,
    auth: &Bearer,
    lifetime: chrono::Duration,
) -> DbResult<String> {
    let secret = new_secret("mgs_")?;
    let expires = estimator::time::format_utc(&(chrono::Utc::now() + lifetime));
    sqlx::query("INSERT INTO sessions (hash, user_id, created_at, expires_at, token_id) VALUES ($1, $2, $3, $4, $5)")
        .bind(hash_secret(&secret))
        .bind(auth.user.id)
        .bind(now())
        .bind(expires)
        .bind(auth.token_id)
        .execute(pool)
        .await?;
    Ok(secret)
}

pub async fn delete_session(pool: &Pool, cookie: &str) -> DbResult<()> {
    sqlx::query("DELETE FROM sessions WHERE hash = $1")
        .bind(hash_secret(cookie))
        .execute(pool)
        .await?;
    Ok(())
}

/// A page of the users, newest first, created within the page's time range (one query).
pub async fn list(pool: &Pool, page: &Page) -> DbResult<Vec<UserRow>> {
    sqlx::query_as("SELECT u.id, u.name, u.role, u.created_at, c.name AS created_by, (SELECT r.name FROM user_lineage l JOIN users r ON r.id = l.ancestor_id WHERE l.user_id = u.id ORDER BY l.depth DESC LIMIT 1) AS root, u.disabled_at FROM users u LEFT JOIN users c ON c.id = u.created_by WHERE TRUE AND ($1 IS NULL OR u.created_at >= $1) AND ($2 IS NULL OR u.created_at < $2) AND ($3 IS NULL OR u.id < $3) ORDER BY u.id DESC LIMIT $4")
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// Who may hold a user's account: the account itself and every account up its creation chain,
/// nearest first, as the database recorded them when the users were created (empty for no
/// such user).
pub async fn holders<'e, E>(ex: E, user_id: i64) -> DbResult<Vec<Holder>>
where
    E: sqlx::Executor<'e, Database = sqlx::Any>,
{
    let rows: Vec<(i64, String, i64)> = sqlx::query_as("SELECT l.ancestor_id, u.name, l.depth FROM user_lineage l JOIN users u ON u.id = l.ancestor_id WHERE l.user_id = $1 ORDER BY l.depth")
        .bind(user_id)
        .fetch_all(ex)
        .await?;
    Ok(rows
        .into_iter()
        .map(|(id, name, depth)| Holder { id, name, depth })
        .collect())
}

/// A user's tokens, newest first.
pub async fn tokens_of(pool: &Pool, user_id: i64, page: &Page) -> DbResult<Vec<TokenRow>> {
    sqlx::query_as("SELECT id, user_id, label, created_at, expires_at, revoked_at, station_id FROM tokens WHERE user_id = $1 AND ($2 IS NULL OR created_at >= $2) AND ($3 IS NULL OR created_at < $3) AND ($4 IS NULL OR id < $4) ORDER BY id DESC LIMIT $5")
        .bind(user_id)
        .bind(&page.from)
        .bind(&page.to)
        .bind(page.after)
        .bind(page.fetch())
        .fetch_all(pool)
        .await
        .map_err(Into::into)
}

/// The owner of a token.
pub async fn token_owner(pool: &Pool, token_id: i64) -> DbResult<Option<i64>> {
    sqlx::query_scalar("SELECT user_id FROM tokens WHERE id = $1")
        .bind(token_id)
        .fetch_optional(pool)
        .await
        .map_err(Into::into)
}

/// Revokes a token and ends its sessions, on behalf of `by`.
pub async fn revoke_token(pool: &Pool, by: i64, token_id: i64) -> DbResult<()> {
    let mut tx = begin_write(pool).await?;
    sqlx::query("UPDATE tokens SET revoked_at = $1 WHERE id = $2 AND revoked_at IS NULL")
        .bind(now())
        .bind(token_id)
        .execute(&mut *tx)
        .await?;
    sqlx::query("DELETE FROM sessions WHERE token_id = $1")
        .bind(token_id)
        .execute(&mut *tx)
        .await?;
    audit(
        &mut tx,
        Some(by),
        "token.revoke",
        &format!("token/{token_id}"),
        None,
    )
    .await?;
    Ok(tx.commit().await?)
}

/// Disables (or enables again) a user on behalf of `by`; disabling ends its sessions at once and
/// makes its tokens give 401. Whether the user exists.
pub async fn set_disabled(pool: &Pool, by: i64, user_id: i64, disabled: bool) -> DbResult<bool> {
    let mut tx = begin_write(pool).await?;
    let when = disabled.then(now);
    let changed = sqlx::query("UPDATE users SET disabled_at = $1 WHERE id = $2")
        .bind(&when)
        .bind(user_id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    if changed == 0 {
        return Ok(false);
    }
    if disabled {
        sqlx::query("DELETE FROM sessions WHERE user_id = $1")
            .bind(user_id)
            .execute(&mut *tx)
            .await?;
    }
    let action = if disabled {
        "user.disable"
    } else {
        "user.enable"
    };
    audit(&mut tx, Some(by), action, &format!("user/{user_id}"), None).await?;
    tx.commit().await?;
    Ok(true)
}

/// Changes a user's role on behalf of `by`; whether the user exists.
pub async fn set_role(pool: &Pool, by: i64, user_id: i64, role: Role) -> DbResult<bool> {
    let mut tx = begin_write(pool).await?;
    let changed = sqlx::query("UPDATE users SET role = $1 WHERE id = $2")
        .bind(role)
        .bind(user_id)
        .execute(&mut *tx)
        .await?
        .rows_affected();
    if changed == 0 {
        return Ok(false);
    }
    let detail = role.as_str();
    audit(
        &mut tx,
        Some(by),
        "user.role",
        &format!("user/{user_id}"),
        Some(detail),
    )
    .await?;
    tx.commit().await?;
    Ok(true)
}

/// Reserves a login (or enrolment) attempt of `client` at `at` and returns its window's start
/// and the attempts in it, this one included: one statement, so that concurrent attempts each
/// get their own count (checking and counting apart let 200 at once through the limit). A
/// window that started before `since` starts again; windows over are forgotten on the way.
pub async fn reserve_login_attempt(
    pool: &Pool,
    client: &str,
    at: &str,
    since: &str,
) -> DbResult<(String, i64)> {
    let counted = sqlx::query_as("INSERT INTO login_failures (client, window_start, failures) VALUES ($1, $2, 1) ON CONFLICT (client) DO UPDATE SET failures = CASE WHEN login_failures.window_start < $3 THEN 1 ELSE login_failures.failures + 1 END, window_start = CASE WHEN login_failures.window_start < $3 THEN $2 ELSE login_failures.window_start END RETURNING window_start, failures")
        .bind(client)
        .bind(at)
        .bind(since)
        .fetch_one(pool)
        .await?;
    sqlx::query("DELETE FROM login_failures WHERE window_start < $1 AND client <> $2")
        .bind(since)
        .bind(client)
        .execute(pool)
        .await?;
    Ok(counted)
}

/// Gives back an attempt of `client` reserved in the window that started at `window_start`,
/// which succeeded (a success is not counted).
pub async fn release_login_attempt(pool: &Pool, client: &str, window_start: &str) -> DbResult<()> {
    sqlx::query("UPDATE login_failures SET failures = failures - 1 WHERE client = $1 AND window_start = $2 AND failures > 0")
        .bind(client)
        .bind(window_start)
        .execute(pool)
        .await?;
    Ok(())
}
