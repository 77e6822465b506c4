//! What handlers take from a request: who is calling ([`Caller`], a bearer token
//! `Authorization: Bearer mgo_…` or the dashboard's session cookie), the role a route needs
//! ([`Require`]), and JSON bodies with a named size limit ([`JsonBody`]). Roles nest:
//! viewer < operator < approver < admin.
use super::AppState;
use crate::db::{self, Role, User};
use crate::domain::from_json;
use crate::http::error::ApiError;
use axum::body::Bytes;
use axum::extract::{FromRequest, FromRequestParts, Request};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, StatusCode};
use serde::de::DeserializeOwned;
use std::marker::PhantomData;

/// Name of the dashboard's session cookie (HttpOnly, SameSite=Strict).
pub const SESSION_COOKIE: &str = "magops_session";

/// Body limit of small JSON documents (login, users, stations) [bytes].
pub const SMALL_JSON: usize = 4096;
/// Body limit of every route but the uploads, enforced by a layer before any handler reads
/// (so that `/login` cannot be sent 32 MiB) [bytes].
pub const SMALL_BODY: usize = 65_536;
/// Body limit of larger JSON documents (satellites, run options, uplink drafts) [bytes].
pub const DOCUMENT_JSON: usize = 65_536;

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
pub fn session_cookie(headers: &HeaderMap) -> Option<String> {
    headers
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
            return match db::users::authenticate(&state.pool, token.trim()).await? {
                Some(b) if b.station_id.is_none() => {
                    super::note_user(&b.user.name);
                    Ok(Caller(b.user))
                }
                // A station's token is valid, but only for its one route.
                Some(_) => Err(ApiError::forbidden(
                    "a station token may only post SiDS telemetry (POST /api/v1/sids/telemetry)",
                )),
                None => Err(ApiError::unauthorized("the token is not valid")),
            };
        }
        if let Some(cookie) = session_cookie(&parts.headers) {
            // A browser sends the cookie on its own, also for another site's forms and
            // scripts: a write by cookie must come from our own pages.
            super::limits::check_same_origin(&parts.method, &parts.headers)?;
            return db::user_by_session(&state.pool, &cookie)
                .await?
                .inspect(|u| super::note_user(&u.name))
                .map(Caller)
                .ok_or_else(|| ApiError::unauthorized("the session has expired; log in again"));
        }
        Err(ApiError::unauthorized(
            "log in: send `Authorization: Bearer TOKEN`",
        ))
    }
}

/// A role a route needs, as a type.
pub trait NeedsRole {
    const ROLE: Role;
}

/// Marker: the viewer role.
pub struct Viewer;
/// Marker: the operator role.
pub struct Operator;
/// Marker: the approver role.
pub struct Approver;
/// Marker: the admin role.
pub struct Admin;

impl NeedsRole for Viewer {
    const ROLE: Role = Role::Viewer;
}
impl NeedsRole for Operator {
    const ROLE: Role = Role::Operator;
}
impl NeedsRole for Approver {
    const ROLE: Role = Role::Approver;
}
impl NeedsRole for Admin {
    const ROLE: Role = Role::Admin;
}

/// The caller, who has at least role `R` (401 without a caller, 403 with too low a role): a
/// handler that takes it cannot forget the check.
pub struct Require<R: NeedsRole>(pub User, PhantomData<R>);

impl<R: NeedsRole> std::ops::Deref for Require<R> {
    type Target = User;
    fn deref(&self) -> &User {
        &self.0
    }
}

impl<R: NeedsRole> FromRequestParts<AppState> for Require<R> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let caller = Caller::from_request_parts(parts, state).await?;
        caller.require(R::ROLE)?;
        Ok(Require(caller.0, PhantomData))
    }
}

/// Who posts SiDS telemetry: a station's own token (as that station), or an operator.
pub enum FrameSender {
    Station(db::users::StationToken),
    Operator(User),
}

impl FrameSender {
    /// The user the frames are recorded under (a station token's issuer).
    pub fn user_id(&self) -> i64 {
        match self {
            FrameSender::Station(t) => t.user.id,
            FrameSender::Operator(u) => u.id,
        }
    }
}

impl FromRequestParts<AppState> for FrameSender {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let bearer = parts
            .headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "))
            .map(|t| t.trim().to_string());
        if let Some(token) = bearer {
            let b = db::users::authenticate(&state.pool, &token)
                .await?
                .ok_or_else(|| ApiError::unauthorized("the token is not valid"))?;
            super::note_user(&b.user.name);
            let Some(t) = b.station() else {
                let caller = Caller(b.user);
                caller.require(Role::Operator)?;
                return Ok(FrameSender::Operator(caller.0));
            };
            // A station token never does more than its issuer may do now: posting frames is
            // an operator's act, so an issuer demoted below operator takes its tokens along.
            if t.user.role < Role::Operator {
                return Err(ApiError::forbidden(format!(
                    "this station token's issuer {} is now {}: it needs the operator role",
                    t.user.name,
                    t.user.role.as_str()
                )));
            }
            return Ok(FrameSender::Station(t));
        }
        let caller = Caller::from_request_parts(parts, state).await?;
        caller.require(Role::Operator)?;
        Ok(FrameSender::Operator(caller.0))
    }
}

/// The body's bytes: 413 past `limit`, 400 for a body that could not be read.
pub async fn body_bytes(req: Request, limit: usize) -> Result<Bytes, ApiError> {
    let bytes = Bytes::from_request(req, &()).await.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::too_large(limit)
        } else {
            ApiError::bad_request(e.body_text())
        }
    })?;
    if bytes.len() > limit {
        return Err(ApiError::too_large(limit));
    }
    Ok(bytes)
}

fn require_json(headers: &HeaderMap) -> Result<(), ApiError> {
    require_type(headers, "application/json")
}

/// 415 unless the body's media type is `want`.
fn require_type(headers: &HeaderMap, want: &str) -> Result<(), ApiError> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let mime = ct.split(';').next().unwrap_or("").trim();
    if mime.eq_ignore_ascii_case(want) {
        Ok(())
    } else {
        Err(ApiError::unsupported(format!(
            "Content-Type must be {want}, not `{ct}`"
        )))
    }
}

/// An `application/x-www-form-urlencoded` body of at most [`SMALL_JSON`] bytes: 415 for another
/// content type, 422 naming a missing or repeated field (axum's `Form` answers plain text).
pub struct FormBody<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for FormBody<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, _: &S) -> Result<Self, Self::Rejection> {
        require_type(req.headers(), "application/x-www-form-urlencoded")?;
        let bytes = body_bytes(req, SMALL_JSON).await?;
        serde_urlencoded::from_bytes(&bytes)
            .map(FormBody)
            .map_err(|e| {
                let detail = format!("form: {e}");
                // serde names the field between backticks: "missing field `noradID`".
                match detail.split('`').nth(1) {
                    Some(field) => {
                        let field = field.to_string();
                        ApiError::unprocessable(detail).field(field)
                    }
                    None => ApiError::unprocessable(detail),
                }
            })
    }
}

/// A JSON body of at most `LIMIT` bytes: 415 for another content type, 413 past the limit, 400
/// naming the line and column of a syntax error, 422 naming the field of a wrong value.
pub struct JsonBody<T, const LIMIT: usize = SMALL_JSON>(pub T);

impl<T: DeserializeOwned, S: Send + Sync, const LIMIT: usize> FromRequest<S>
    for JsonBody<T, LIMIT>
{
    type Rejection = ApiError;

    async fn from_request(req: Request, _: &S) -> Result<Self, Self::Rejection> {
        require_json(req.headers())?;
        let bytes = body_bytes(req, LIMIT).await?;
        Ok(JsonBody(from_json(&bytes)?))
    }
}

/// Like [`JsonBody`], but an empty body (with any content type) is `None`.
pub struct OptionalJsonBody<T, const LIMIT: usize = SMALL_JSON>(pub Option<T>);

impl<T: DeserializeOwned, S: Send + Sync, const LIMIT: usize> FromRequest<S>
    for OptionalJsonBody<T, LIMIT>
{
    type Rejection = ApiError;

    async fn from_request(req: Request, _: &S) -> Result<Self, Self::Rejection> {
        let headers = req.headers().clone();
        let bytes = body_bytes(req, LIMIT).await?;
        if bytes.is_empty() {
            return Ok(OptionalJsonBody(None));
        }
        require_json(&headers)?;
        Ok(OptionalJsonBody(Some(from_json(&bytes)?)))
    }
}

/// A raw body of at most the service's configured size.
pub struct RawBody(pub Bytes);

impl FromRequest<AppState> for RawBody {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &AppState) -> Result<Self, Self::Rejection> {
        Ok(RawBody(body_bytes(req, state.config.max_body_bytes).await?))
    }
}
