//! Logging in and out, and who the caller is with what they may do.
use crate::db::{self, Role};
use crate::domain::uplinks::DownloadFormat;
use crate::http::dto;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{session_cookie, Caller, JsonBody, SESSION_COOKIE};
use crate::http::limits::ClientAddr;
use crate::http::AppState;
use crate::plots::PlotName;
use axum::extract::State;
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// How long a dashboard session lasts [h].
pub const SESSION_HOURS: i64 = 12;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginIn {
    /// An API token; the session cookie then stands for it.
    pub token: String,
}

/// Exchanges a token for an HttpOnly, SameSite=Strict session cookie (`Secure` too when
/// `--public-url` is https) for the dashboard's login; the session ends with the token.
/// Attempts are throttled per client (429): each is counted before the token is looked at,
/// and a right one is given back.
#[utoipa::path(post, path = "/api/v1/login", security(()), request_body = LoginIn, responses((status = 200, body = dto::User), (status = 401, body = Problem), (status = 429, body = Problem)), extensions(("x-min-role" = json!("none"))))]
pub async fn login(
    State(s): State<AppState>,
    client: ClientAddr,
    JsonBody(input): JsonBody<LoginIn>,
) -> ApiResult<Response> {
    let attempt = crate::http::limits::check_login(&s.pool, client.0).await?;
    // A station's token opens no browser session.
    let auth = db::users::authenticate(&s.pool, input.token.trim())
        .await?
        .filter(|b| b.station_id.is_none());
    let Some(auth) = auth else {
        crate::http::limits::login_failed(&s.pool, client.0).await;
        return Err(ApiError::unauthorized(
            "the token is not valid (unknown, revoked or expired, or its user is disabled)",
        ));
    };
    attempt.succeeded(&s.pool).await;
    let lifetime = chrono::Duration::hours(SESSION_HOURS);
    let cookie = db::create_session(&s.pool, &auth, lifetime).await?;
    let user = auth.user;
    let max_age = lifetime.num_seconds();
    let set = format!(
        "{SESSION_COOKIE}={cookie}; HttpOnly; SameSite=Strict; Path=/; Max-Age={max_age}{}",
        secure(&s)
    );
    Ok(([(header::SET_COOKIE, set)], Json(dto::User::from(user))).into_response())
}

/// `; Secure` when browsers reach the service over https, which `--public-url` says. MagOps
/// itself speaks plain HTTP (TLS ends at a proxy in front of it) and trusts no proxy's
/// `X-Forwarded-Proto`: any client could send that header.
fn secure(s: &AppState) -> &'static str {
    let https = s.config.public_url.as_deref().is_some_and(|u| {
        u.trim()
            .get(..8)
            .is_some_and(|p| p.eq_ignore_ascii_case("https://"))
    });
    if https {
        "; Secure"
    } else {
        ""
    }
}

/// Ends the session of the cookie sent.
#[utoipa::path(post, path = "/api/v1/logout", responses((status = 204)), extensions(("x-min-role" = json!("none"))))]
pub async fn logout(State(s): State<AppState>, headers: HeaderMap) -> ApiResult<Response> {
    if let Some(c) = session_cookie(&headers) {
        db::delete_session(&s.pool, &c).await?;
    }
    let clear = format!(
        "{SESSION_COOKIE}=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0{}",
        secure(&s)
    );
    Ok((StatusCode::NO_CONTENT, [(header::SET_COOKIE, clear)]).into_response())
}

/// The caller.
#[utoipa::path(get, path = "/api/v1/me", responses((status = 200, body = dto::User), (status = 401, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn me(caller: Caller) -> Json<dto::User> {
    Json(caller.0.into())
}

/// What the dashboard needs to know of the server instead of keeping its own copy.
#[derive(Serialize, ToSchema)]
pub struct MetaOut {
    /// The caller.
    pub me: dto::User,
    /// What the caller's role may do.
    pub permissions: dto::Permissions,
    /// Every role, lowest first.
    pub roles: Vec<dto::Role>,
    /// The roles whose rights the caller has (its own and those below it).
    pub acts_as: Vec<dto::Role>,
    /// The plots of `/api/v1/runs/{id}/plots/{name}.svg`, in display order.
    pub plots: Vec<dto::PlotName>,
    /// The formats of `/api/v1/uplinks/{id}/download`.
    pub download_formats: Vec<dto::DownloadFormat>,
    /// The default number of attitude starts of a run.
    pub default_attitude_starts: usize,
}

/// The caller with its permissions, and the server's lists (plots, roles, download formats).
#[utoipa::path(get, path = "/api/v1/meta", responses((status = 200, body = MetaOut), (status = 401, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn meta(caller: Caller) -> Json<MetaOut> {
    let me = caller.0;
    Json(MetaOut {
        permissions: me.role.permissions().into(),
        roles: Role::ALL.into_iter().map(Into::into).collect(),
        acts_as: Role::ALL
            .into_iter()
            .filter(|r| *r <= me.role)
            .map(Into::into)
            .collect(),
        plots: PlotName::ALL.into_iter().map(Into::into).collect(),
        download_formats: DownloadFormat::ALL.into_iter().map(Into::into).collect(),
        default_attitude_starts: estimator::pipeline::Options::default().attitude_starts,
        me: me.into(),
    })
}
