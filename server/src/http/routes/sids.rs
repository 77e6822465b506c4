//! The SiDS intake (see `crate::sids`): with a token in the `Authorization` header, or with the
//! station's token in the path, for the stock clients (gr-satellites, the SatNOGS network) that
//! cannot add a header. docs/sids.md says what each takes.
use crate::app::live::{names_station, station_named};
use crate::db::{self, users::StationToken, Role};
use crate::http::dto::{SidsForm, Taken};
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{body_bytes, FrameSender, SMALL_JSON};
use crate::http::AppState;
use crate::radio::Callsign;
use axum::extract::{Path, Request, State};
use axum::http::{header, StatusCode};
use axum::Json;
use serde_json::{Map, Value};
use std::collections::HashSet;

/// Takes one frame as SatNOGS and gr-satellites send it (`application/x-www-form-urlencoded`:
/// `noradID`, `source`, `timestamp`, `frame` hex, `locator=longLat`, `longitude`, `latitude`;
/// in the body, the query string, or both, where a field given in both must agree), with an
/// operator's bearer token or a station's own (`POST /api/v1/stations/{id}/tokens`, which may
/// do nothing else, and only with its station's callsign, with or without an SSID, or its name
/// as `source`): stored as received, decoded, de-duplicated across stations (equal bytes
/// received within 5 s), grouped into passes (a new one after 10 minutes without frames); a
/// pass is reconstructed when it closes. A `timestamp` without a zone is UTC. Refused: a
/// `timestamp` more than a day from now (422), a reading no sensor gives (422 naming `frame`),
/// a station's frames past its rate, and a frame that would open a live pass past the
/// station's cap of open passes per satellite (429 with `Retry-After`).
#[utoipa::path(post, path = "/api/v1/sids/telemetry", request_body(content = SidsForm, content_type = "application/x-www-form-urlencoded", description = "SiDS form (or the same fields in the query string)"), responses((status = 201, body = Taken), (status = 403, body = Problem, description = "a station's token with another station's `source`"), (status = 415, body = Problem), (status = 422, body = Problem), (status = 429, body = Problem, description = "the station's rate or open-pass cap is reached; see `Retry-After`")), extensions(("x-min-role" = json!("operator"))))]
pub async fn telemetry(
    State(s): State<AppState>,
    sender: FrameSender,
    req: Request,
) -> ApiResult<(StatusCode, Json<Taken>)> {
    let form = sids_form(req).await?;
    let (user, station) = match &sender {
        FrameSender::Station(t) => (t.user.id, Some(t)),
        FrameSender::Operator(u) => (u.id, None),
    };
    take(&s, user, station, form).await
}

/// [`telemetry`] for a client that cannot send a header: the station's own token is the path
/// (`POST /api/v1/stations/{id}/tokens` issues it), and nothing else authenticates here (no
/// header, no cookie). The same form, rules and answers; a token that is not a valid station
/// token is 401. Logs and metrics name the route template only, never the token.
#[utoipa::path(post, path = "/api/v1/sids/{station_token}/telemetry", params(("station_token" = String, Path, description = "the station's token (`mgs_…`), as issued by `POST /api/v1/stations/{id}/tokens`")), request_body(content = SidsForm, content_type = "application/x-www-form-urlencoded", description = "SiDS form (or the same fields in the query string)"), responses((status = 201, body = Taken), (status = 401, body = Problem, description = "not a valid station token"), (status = 403, body = Problem, description = "a user's token in the path, an issuer no longer an operator, or another station's `source`"), (status = 415, body = Problem), (status = 422, body = Problem), (status = 429, body = Problem, description = "the station's rate or open-pass cap is reached; see `Retry-After`")), security(()), extensions(("x-min-role" = json!("none"))))]
pub async fn telemetry_by_path(
    State(s): State<AppState>,
    Path(token): Path<String>,
    req: Request,
) -> ApiResult<(StatusCode, Json<Taken>)> {
    // The token first: a stranger learns nothing about the form.
    let station = station_of_path(&s, &token).await?;
    let form = sids_form(req).await?;
    take(&s, station.user.id, Some(&station), form).await
}

/// The station token given in the path. A user's token is refused there: a path is written
/// into proxies' and clients' logs, which a station's token (that may only post frames) may
/// afford and a user's may not.
async fn station_of_path(s: &AppState, token: &str) -> ApiResult<StationToken> {
    let bearer = db::users::authenticate(&s.pool, token.trim())
        .await?
        .ok_or_else(|| {
            ApiError::unauthorized(
                "the station token in the path is not valid (never issued, revoked or expired)",
            )
        })?;
    let Some(t) = bearer.station() else {
        return Err(ApiError::forbidden(
            "a user's token is never taken from the path (paths end up in logs): send it as \
             `Authorization: Bearer TOKEN` to POST /api/v1/sids/telemetry, or give a station's \
             token (POST /api/v1/stations/{id}/tokens) here",
        ));
    };
    // As with the header: a station token never does more than its issuer may do now.
    if t.user.role < Role::Operator {
        return Err(ApiError::forbidden(format!(
            "this station token's issuer {} is now {}: it needs the operator role",
            t.user.name,
            t.user.role.as_str()
        )));
    }
    Ok(t)
}

/// Checks whose frame it is and takes it. A station's token posts only as its station
/// (`source` its callsign, with or without an SSID, or its name: 403 otherwise); an operator
/// relays any station, named by a callsign or by a station's name (422 otherwise).
async fn take(
    s: &AppState,
    user: i64,
    station: Option<&StationToken>,
    form: SidsForm,
) -> ApiResult<(StatusCode, Json<Taken>)> {
    let mut frame = crate::app::live::SidsForm::from(form).validated()?;
    let call = Callsign::parse(&frame.source);
    match station {
        Some(t) => {
            let name = db::stations::by_id(&s.pool, t.station_id)
                .await?
                .map(|r| r.name)
                .unwrap_or_default();
            if !names_station(&frame.source, t.station_callsign.as_deref(), &name) {
                let call = t.station_callsign.as_deref().unwrap_or("no callsign");
                return Err(ApiError::forbidden(format!(
                    "this token is station {}'s ({call}, named `{name}`); `source` `{}` is neither its callsign (with or without an SSID) nor its name",
                    t.station_id, frame.source
                ))
                .field("source"));
            }
        }
        None if call.is_err() && station_named(&s.pool, &frame.source).await?.is_none() => {
            return Err(ApiError::unprocessable(format!(
                "`source` `{}` is neither a callsign ({}) nor a station's name",
                frame.source,
                call.as_ref().err().map_or("", String::as_str)
            ))
            .field("source"));
        }
        None => {}
    }
    if let Ok(c) = call {
        frame.source = c.to_string();
    }
    let who = crate::app::live::Sender {
        user,
        station: station.map(|t| t.station_id),
    };
    let limits = crate::app::live::LiveLimits::of(&s.config);
    let taken = crate::app::live::take(&s.pool, who, &frame, &limits).await?;
    Ok((StatusCode::CREATED, Json(taken.into())))
}

/// The SiDS form from the query string and the body (`application/x-www-form-urlencoded`, at
/// most [`SMALL_JSON`] bytes; 415 for a body of another type). gr-satellites sends every field
/// in both: a field given in both must have the same value in both (422 naming it otherwise,
/// rather than guessing which one the client meant); a field given twice in one of them, 422.
async fn sids_form(req: Request) -> ApiResult<SidsForm> {
    let query = req.uri().query().unwrap_or("").to_string();
    let content_type = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("")
        .to_string();
    let body = body_bytes(req, SMALL_JSON).await?;
    let mime = content_type.split(';').next().unwrap_or("").trim();
    if !body.is_empty() && !mime.eq_ignore_ascii_case("application/x-www-form-urlencoded") {
        return Err(ApiError::unsupported(format!(
            "Content-Type must be application/x-www-form-urlencoded, not `{content_type}`"
        )));
    }
    let pairs = |text: &[u8], part: &str| {
        serde_urlencoded::from_bytes::<Vec<(String, String)>>(text)
            .map_err(|e| ApiError::bad_request(format!("the {part} is not a form: {e}")))
    };
    let fields = merged(
        pairs(query.as_bytes(), "query string")?,
        pairs(&body, "body")?,
    )?;
    serde_json::from_value(Value::Object(fields)).map_err(|e| {
        let detail = format!("form: {e}");
        // serde names the field between backticks: "missing field `noradID`".
        match detail.split('`').nth(1).map(str::to_string) {
            Some(field) => ApiError::unprocessable(detail).field(field),
            None => ApiError::unprocessable(detail),
        }
    })
}

/// The fields of the query string and of the body as one form (see [`sids_form`]).
fn merged(
    query: Vec<(String, String)>,
    body: Vec<(String, String)>,
) -> ApiResult<Map<String, Value>> {
    let mut fields = Map::new();
    for (part, pairs) in [("query string", query), ("body", body)] {
        let mut seen = HashSet::new();
        for (key, value) in pairs {
            if !seen.insert(key.clone()) {
                return Err(ApiError::unprocessable(format!(
                    "`{key}` is given twice in the {part}"
                ))
                .field(key));
            }
            match fields.get(&key).and_then(Value::as_str) {
                Some(before) if before != value => {
                    return Err(ApiError::unprocessable(format!(
                        "`{key}` is `{before}` in the query string and `{value}` in the body: a field given in both must agree"
                    ))
                    .field(key));
                }
                _ => {
                    fields.insert(key, Value::String(value));
                }
            }
        }
    }
    Ok(fields)
}

#[cfg(test)]
mod tests {
    use super::merged;

    fn pairs(p: &[(&str, &str)]) -> Vec<(String, String)> {
        p.iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn query_and_body_merge_when_they_agree() {
        let q = pairs(&[("noradID", "43595"), ("source", "R2TST")]);
        let b = pairs(&[("noradID", "43595"), ("frame", "AA")]);
        let m = merged(q, b).unwrap();
        assert_eq!(m.len(), 3);
        assert_eq!(m["frame"], "AA");
    }

    #[test]
    fn a_disagreement_or_a_repeat_names_the_field() {
        let e = merged(pairs(&[("frame", "AA")]), pairs(&[("frame", "BB")])).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("frame"));
        assert!(e.detail.contains("must agree"), "{}", e.detail);
        let e = merged(pairs(&[]), pairs(&[("source", "A"), ("source", "A")])).unwrap_err();
        assert_eq!(
            (e.field.as_deref(), e.status.as_u16()),
            (Some("source"), 422)
        );
    }
}
