//! The mission's TLE feed (see `crate::jobs::tle_fetch`, docs/tle-feed.md): an admin sets the
//! URL, since it decides where MagOps connects to; an operator may see it and fetch it now (a
//! fetch only adds element sets of the satellites' own NORAD ids, each epoch once), as a
//! SatNOGS station owner refreshes TLEs or a Yamcs operator reloads a data link.
use crate::db;
use crate::http::dto::{FetchReport, TleSourceRow};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Admin, JsonBody, Operator, Require};
use crate::http::AppState;
use crate::jobs::tle_fetch;
use crate::outbound::{redacted, Outbound};
use axum::extract::State;
use axum::Json;
use serde::Deserialize;
use utoipa::ToSchema;

#[derive(Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TleSourceIn {
    /// Where each satellite's OMM JSON is fetched, `{norad}` standing for its NORAD id, e.g.
    /// `https://celestrak.org/NORAD/elements/gp.php?CATNR={norad}&FORMAT=json` (http or https;
    /// a public address unless the service runs with `--allow-private-targets`); `null`
    /// removes the feed.
    #[schema(
        format = "uri",
        max_length = 2000,
        pattern = r"^https?://[^/\s]\S*\{norad\}"
    )]
    pub url: Option<String>,
}

/// The TLE feed, if one is set (operator: the URL may hold a provider's key).
#[utoipa::path(get, path = "/api/v1/tle-source", responses((status = 200, body = Option<TleSourceRow>)), extensions(("x-min-role" = json!("operator"))))]
pub async fn get_tle_source(
    State(s): State<AppState>,
    _user: Require<Operator>,
) -> ApiResult<Json<Option<TleSourceRow>>> {
    Ok(Json(db::tles::source(&s.pool).await?.map(Into::into)))
}

/// Sets or removes the TLE feed (admin): the URL with `{norad}` is fetched for every satellite
/// with a NORAD id every `--tle-fetch-hours` (first at the next check, within a minute) and on
/// `POST /api/v1/tle-source/fetch`, under the outbound rule of webhooks (no internal address
/// unless `--allow-private-targets`, no redirect, no proxy). Audited with its scheme and host.
#[utoipa::path(put, path = "/api/v1/tle-source", request_body = TleSourceIn, responses((status = 200, body = Option<TleSourceRow>), (status = 422, body = Problem)), extensions(("x-min-role" = json!("admin"))))]
pub async fn put_tle_source(
    State(s): State<AppState>,
    admin: Require<Admin>,
    JsonBody(input): JsonBody<TleSourceIn>,
) -> ApiResult<Json<Option<TleSourceRow>>> {
    let detail = match &input.url {
        Some(url) => {
            let outbound = Outbound::new(s.config.allow_private_targets);
            tle_fetch::check_url(url, &outbound)
                .map_err(|e| ApiError::unprocessable(e).field("url"))?;
            // A name that resolves only to internal addresses now is refused now; one that
            // changes later, at each fetch by the resolver.
            outbound
                .check_now(&tle_fetch::url_for(url, 25544))
                .await
                .map_err(|e| ApiError::unprocessable(e).field("url"))?;
            redacted(url)
        }
        None => "removed".into(),
    };
    crate::app::tles::set_source(&s.pool, admin.id, input.url.as_deref(), &detail).await?;
    Ok(Json(db::tles::source(&s.pool).await?.map(Into::into)))
}

/// Fetches the TLE feed now for every satellite with a NORAD id (operator), and answers what
/// each satellite got: the epochs stored (each new epoch once, audited `tle.fetch`), those it
/// had, or why it failed (audited `tle.fetch_failed`, the webhook event `tle.fetch_failed`,
/// `magops_tle_fetch_failures_total`). 409 when no feed is set. One fetch at a time: a second
/// request waits for the first.
#[utoipa::path(post, path = "/api/v1/tle-source/fetch", responses((status = 200, body = FetchReport), (status = 409, body = Problem)), extensions(("x-min-role" = json!("operator"))))]
pub async fn fetch_tle_source(
    State(s): State<AppState>,
    user: Require<Operator>,
) -> ApiResult<Json<FetchReport>> {
    let source = db::tles::source(&s.pool).await?.ok_or_else(|| {
        ApiError::conflict(
            "no TLE feed is set: an admin sets one with PUT /api/v1/tle-source {\"url\"}",
        )
    })?;
    let outbound = Outbound::new(s.config.allow_private_targets);
    let report = tle_fetch::fetch_all(
        &s.pool,
        &outbound,
        &source.url,
        Some(user.id),
        Some(&s.metrics),
    )
    .await?;
    Ok(Json(report.into()))
}
