//! The SiDS intake (see `crate::sids`).
use crate::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{FormBody, FrameSender};
use crate::http::AppState;
use crate::sids::{SidsForm, Taken};
use axum::extract::State;
use axum::http::StatusCode;
use axum::Json;

/// Takes one frame as SatNOGS and gr-satellites send it (`application/x-www-form-urlencoded`:
/// `noradID`, `source`, `timestamp`, `frame` hex, `locator=longLat`, `longitude`, `latitude`),
/// with an operator's bearer token or a station's own (`POST /api/v1/stations/{id}/tokens`,
/// which may do nothing else, and only with its station's callsign as `source`): stored as received, decoded, de-duplicated across stations,
/// grouped into passes (a new one after 10 minutes without frames); a pass is reconstructed
/// when it closes. Refused: a `timestamp` more than a day from now (422), a reading no sensor
/// gives (422 naming `frame`), a station's frames past its rate, and a frame that would open a
/// live pass past the station's cap of open passes per satellite (429 with `Retry-After`).
#[utoipa::path(post, path = "/api/v1/sids/telemetry", request_body(content = SidsForm, content_type = "application/x-www-form-urlencoded", description = "SiDS form"), responses((status = 201, body = Taken), (status = 422, body = Problem), (status = 429, body = Problem, description = "the station's rate or open-pass cap is reached; see `Retry-After`")), extensions(("x-min-role" = json!("operator"))))]
pub async fn telemetry(
    State(s): State<AppState>,
    sender: FrameSender,
    FormBody(form): FormBody<SidsForm>,
) -> ApiResult<(StatusCode, Json<Taken>)> {
    let frame = form.validated()?;
    // A station's token speaks for that station only: not for another callsign.
    // A station without a callsign cannot say whose frames are its own: its token posts none.
    if let FrameSender::Station(t) = &sender {
        let Some(call) = t.station_callsign.as_deref() else {
            return Err(ApiError::forbidden(format!(
                "this token is station {}'s, which has no callsign to check `source` against: \
                 set the station's callsign",
                t.station_id
            ))
            .field("source"));
        };
        if !call.eq_ignore_ascii_case(&frame.source) {
            return Err(ApiError::forbidden(format!(
                "this token is station {}'s ({call}); `source` is {}",
                t.station_id, frame.source
            ))
            .field("source"));
        }
    }
    let who = crate::sids::Sender {
        user: sender.user_id(),
        station: match &sender {
            FrameSender::Station(t) => Some(t.station_id),
            FrameSender::Operator(_) => None,
        },
    };
    let limits = crate::sids::Limits::of(&s.config);
    let taken = crate::sids::take(&s.pool, who, &frame, &limits).await?;
    Ok((StatusCode::CREATED, Json(taken)))
}
