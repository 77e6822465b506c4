//! Users (admin), enrolment (the user itself), and tokens (their owner or an admin). An admin
//! creates a user and gets a one-time enrolment code for it, never a token: only the user, by
//! spending the code, ever holds its token, so an admin cannot act as anyone else.
use super::created;
use crate::app::users as app;
use crate::config::ENROLMENT_HOURS;
use crate::db;
use crate::domain::users::self_or_admin;
use crate::http::dto::{Role, TokenRow, User, UserRow};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, Caller, JsonBody, Require};
use crate::http::page::{self, List, PageQuery};
use crate::http::AppState;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserIn {
    /// 1–64 printable characters.
    #[schema(
        min_length = 1,
        max_length = 64,
        pattern = r"^[^\x00-\x1f\x7f-\x9f]*[^\s\x00-\x1f\x7f-\x9f][^\x00-\x1f\x7f-\x9f]*$"
    )]
    pub name: String,
    pub role: Role,
}

/// A new user and the one-time code it enrols with (shown only in this answer).
#[derive(Serialize, ToSchema)]
pub struct EnrolmentOut {
    pub user: User,
    /// Give this to the user: `POST /api/v1/enrol` exchanges it, once, for the user's token.
    pub enrolment_code: String,
    pub expires_at: String,
}

/// Creates a new user and a one-time enrolment code for it (admin). An existing name is a 409:
/// nobody gets a token for a user who exists.
#[utoipa::path(post, path = "/api/v1/users", request_body = UserIn, responses((status = 201, body = EnrolmentOut), (status = 403, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn create_user(
    State(s): State<AppState>,
    admin: Require<Admin>,
    JsonBody(input): JsonBody<UserIn>,
) -> ApiResult<Response> {
    let (user, enrolment_code, expires_at) = app::create(
        &s.pool,
        &admin,
        &input.name,
        input.role.into(),
        ENROLMENT_HOURS,
    )
    .await?;
    Ok(created(
        format!("/api/v1/users/{}", user.id),
        EnrolmentOut {
            user: user.into(),
            enrolment_code,
            expires_at,
        },
    ))
}

/// A page of the users and their roles, newest first; `from`/`to` on their creation (admin;
/// one query).
#[utoipa::path(get, path = "/api/v1/users", params(PageQuery), responses((status = 200, body = List<UserRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn list_users(
    State(s): State<AppState>,
    _admin: Require<Admin>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    let page = q.checked()?;
    let rows: Vec<UserRow> = db::users::list(&s.pool, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |x: &UserRow| x.id))
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EnrolIn {
    /// The one-time code the admin gave.
    pub code: String,
    /// A name for the token (e.g. the machine it lives on), 1–64 printable characters.
    #[schema(
        min_length = 1,
        max_length = 64,
        pattern = r"^[^\x00-\x1f\x7f-\x9f]*[^\s\x00-\x1f\x7f-\x9f][^\x00-\x1f\x7f-\x9f]*$"
    )]
    pub label: Option<String>,
}

/// The caller's new token, shown only once.
#[derive(Serialize, ToSchema)]
pub struct TokenOut {
    pub user: User,
    pub token: String,
}

/// Exchanges a one-time enrolment code for the user's own token (no authentication; the code
/// is spent; throttled like `/login`).
#[utoipa::path(post, path = "/api/v1/enrol", security(()), request_body = EnrolIn, responses((status = 201, body = TokenOut), (status = 401, body = Problem), (status = 429, body = Problem)), extensions(("x-min-role" = json!("none"))))]
pub async fn enrol(
    State(s): State<AppState>,
    client: crate::http::limits::ClientAddr,
    JsonBody(input): JsonBody<EnrolIn>,
) -> ApiResult<Response> {
    crate::http::limits::check_login(&s.pool, client.0).await?;
    let spent = app::enrol(
        &s.pool,
        &input.code,
        input.label.as_deref(),
        s.config.token_days,
    )
    .await?;
    let Some((user, token)) = spent else {
        crate::http::limits::login_failed(&s.pool, client.0).await;
        return Err(ApiError::unauthorized(
            "the enrolment code is not valid (spent, expired or unknown)",
        ));
    };
    Ok(created(
        format!("/api/v1/users/{}/tokens", user.id),
        TokenOut {
            user: user.into(),
            token,
        },
    ))
}

/// A page of a user's tokens, newest first, without their secrets (the user itself or an
/// admin); `from`/`to` on their creation.
#[utoipa::path(get, path = "/api/v1/users/{id}/tokens", params(("id" = i64, Path), PageQuery), responses((status = 200, body = List<TokenRow>), (status = 403, body = Problem), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn list_tokens(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
    Query(q): Query<PageQuery>,
    uri: Uri,
) -> ApiResult<Response> {
    self_or_admin(caller.0.id, caller.0.role, id)?;
    let page = q.checked()?;
    let rows: Vec<TokenRow> = db::users::tokens_of(&s.pool, id, &page)
        .await?
        .into_iter()
        .map(Into::into)
        .collect();
    Ok(page::respond(&uri, &page, rows, |t: &TokenRow| t.id))
}

/// Revokes a token (its owner or an admin): it gives 401 from now on, and its sessions end.
/// Another user's token is a 404, as a missing one is: token ids are not told apart.
#[utoipa::path(delete, path = "/api/v1/tokens/{id}", params(("id" = i64, Path)), responses((status = 204), (status = 403, body = Problem, description = "a station's token, which may only post frames"), (status = 404, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn revoke_token(
    State(s): State<AppState>,
    caller: Caller,
    Path(id): Path<i64>,
) -> ApiResult<Response> {
    app::revoke_token(&s.pool, &caller.0, id).await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserPatch {
    /// `true` disables the user (its tokens and sessions give 401); `false` enables it again.
    pub disabled: Option<bool>,
    /// A new role.
    pub role: Option<Role>,
}

/// Disables or enables a user, or changes its role (admin; not its own, so that an admin
/// cannot lock everyone out).
#[utoipa::path(patch, path = "/api/v1/users/{id}", params(("id" = i64, Path)), request_body = UserPatch, responses((status = 204), (status = 404, body = Problem), (status = 409, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn patch_user(
    State(s): State<AppState>,
    admin: Require<Admin>,
    Path(id): Path<i64>,
    JsonBody(input): JsonBody<UserPatch>,
) -> ApiResult<Response> {
    app::change(
        &s.pool,
        &admin,
        id,
        input.disabled,
        input.role.map(Into::into),
    )
    .await?;
    Ok(StatusCode::NO_CONTENT.into_response())
}
