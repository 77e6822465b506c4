//! Users and their tokens (admin).
use super::created;
use crate::db::{self, users::UserRow, Role, User};
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Require};
use crate::http::AppState;
use axum::extract::State;
use axum::response::Response;
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Longest user name [characters].
const NAME_MAX: usize = 64;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserIn {
    pub name: String,
    pub role: Role,
}

/// A new token, shown only once.
#[derive(Serialize, ToSchema)]
pub struct TokenOut {
    pub user: User,
    pub token: String,
}

/// Creates a user (or changes its role) and issues a token, shown only in this answer (admin).
#[utoipa::path(post, path = "/api/v1/users", request_body = UserIn, responses((status = 201, body = TokenOut), (status = 403, body = Problem)))]
pub async fn create_user(
    State(s): State<AppState>,
    _admin: Require<Admin>,
    JsonBody(input): JsonBody<UserIn>,
) -> ApiResult<Response> {
    let name = input.name.trim();
    if name.is_empty() || name.len() > NAME_MAX {
        return Err(ApiError::unprocessable("`name` must be 1–64 characters").field("name"));
    }
    let (user, token) = db::create_token(&s.pool, name, input.role)
        .await
        .map_err(ApiError::internal)?;
    Ok(created(
        format!("/api/v1/users/{}", user.id),
        TokenOut { user, token },
    ))
}

/// Users and their roles (admin).
#[utoipa::path(get, path = "/api/v1/users", responses((status = 200, body = [UserRow])))]
pub async fn list_users(
    State(s): State<AppState>,
    _admin: Require<Admin>,
) -> ApiResult<Json<Vec<UserRow>>> {
    Ok(Json(db::users::list(&s.pool).await?))
}
