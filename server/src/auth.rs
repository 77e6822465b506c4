//! Who is calling: a bearer token (`Authorization: Bearer mgo_…`) or the dashboard's session
//! cookie. Roles nest: viewer < operator < approver < admin.
use crate::db::{self, Role, User};
use crate::error::ApiError;
use crate::AppState;
use axum::extract::FromRequestParts;
use axum::http::header;
use axum::http::request::Parts;

/// Name of the dashboard's session cookie (HttpOnly, SameSite=Strict).
pub const SESSION_COOKIE: &str = "magops_session";

/// The authenticated caller of a request.
pub struct Caller(pub User);

impl Caller {
    /// Refuses with 403 unless the caller has at least `role`.
    pub fn require(&self, role: Role) -> Result<&User, ApiError> {
        if self.0.role >= role {
            Ok(&self.0)
        } else {
            Err(ApiError::forbidden(format!(
                "this needs the {} role; {} is {}",
                role.as_str(),
                self.0.name,
                self.0.role.as_str()
            )))
        }
    }
}

/// The session cookie's value, if the request carries one.
pub fn session_cookie(parts: &Parts) -> Option<String> {
    parts
        .headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .find_map(|c| {
            let (k, v) = c.trim().split_once('=')?;
            (k == SESSION_COOKIE).then(|| v.to_string())
        })
}

impl FromRequestParts<AppState> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        if let Some(value) = parts.headers.get(header::AUTHORIZATION) {
            let text = value
                .to_str()
                .map_err(|_| ApiError::unauthorized("the Authorization header is not text"))?;
            let token = text
                .strip_prefix("Bearer ")
                .ok_or_else(|| ApiError::unauthorized("Authorization must be `Bearer TOKEN`"))?;
            return db::user_by_token(&state.pool, token.trim())
                .await?
                .map(Caller)
                .ok_or_else(|| ApiError::unauthorized("the token is not valid"));
        }
        if let Some(cookie) = session_cookie(parts) {
            return db::user_by_session(&state.pool, &cookie)
                .await?
                .map(Caller)
                .ok_or_else(|| ApiError::unauthorized("the session has expired; log in again"));
        }
        Err(ApiError::unauthorized(
            "log in: send `Authorization: Bearer TOKEN`",
        ))
    }
}
