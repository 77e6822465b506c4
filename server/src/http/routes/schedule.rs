//! The pass schedule: every satellite × station pass of a window, sorted by AOS, as JSON or as
//! iCalendar (RFC 5545) for the operators' calendars.
use crate::db::{self, Page};
use crate::domain::uplinks::UplinkState;
use crate::http::error::{ApiError, ApiResult, Problem};
use crate::http::extract::{Require, Viewer};
use crate::http::AppState;
use crate::radio::package::Fields;
use axum::extract::{Query, State};
use axum::http::{header, HeaderMap};
use axum::response::{IntoResponse, Response};
use axum::Json;
use estimator::orbit::Tle;
use estimator::passes::{pass_track, predict_passes, Station};
use estimator::time::{format_utc, parse_utc};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Default window [h].
const DEFAULT_HOURS: f64 = 48.0;
/// Longest window [h].
const MAX_HOURS: f64 = 168.0;
/// Satellites and stations the schedule takes (the first ones by id); more are refused so that
/// one request's work stays bounded.
const MAX_OBJECTS: i64 = 50;
/// Satellite × station × hours of prediction one request may ask for (each pair-hour is about
/// 0.1 ms of SGP4 and look angles; 20 000 is about 2 s of one core).
const MAX_PAIR_HOURS: f64 = 20_000.0;
/// Downlink frequency of the tracks' Doppler [Hz] (SiriusSat's 435.570 MHz).
const DOWNLINK_HZ: f64 = 435.570e6;
/// Bounds of the look-angle step [s].
const TRACK_STEP_S: std::ops::RangeInclusive<f64> = 1.0..=600.0;

#[derive(Deserialize, IntoParams)]
pub struct ScheduleQuery {
    /// Window length from now (or `from`) [h], at most 168; 48 by default.
    #[param(exclusive_minimum = 0.0, maximum = 168.0)]
    pub hours: Option<f64>,
    /// Window start (UTC, RFC 3339); now by default.
    #[param(format = DateTime)]
    pub from: Option<String>,
    /// Only this satellite.
    pub satellite_id: Option<i64>,
    /// Only this station.
    pub station_id: Option<i64>,
    /// Include look angles every this many seconds for each pass (none by default).
    #[param(minimum = 1.0, maximum = 600.0)]
    pub track_step_s: Option<f64>,
    /// `ics` for iCalendar without an `Accept: text/calendar` header (links in a browser).
    pub format: Option<String>,
}

/// One predicted pass of a satellite over a station.
#[derive(Serialize, ToSchema, Clone)]
pub struct ScheduledPass {
    pub satellite_id: i64,
    pub satellite: String,
    pub norad_id: Option<i64>,
    pub station_id: i64,
    pub station: String,
    pub aos_utc: String,
    pub tca_utc: String,
    pub los_utc: String,
    pub max_elevation_deg: f64,
    pub aos_azimuth_deg: f64,
    pub los_azimuth_deg: f64,
    pub duration_s: f64,
    /// The pass starts or ends at the window's edge.
    pub partial: bool,
    /// Approved, unsent packages of this satellite valid during the pass (ids): one could be
    /// sent on it.
    pub uplinks_waiting: Vec<i64>,
    /// Indices (in `passes`) of other passes at the same station that overlap this one: the
    /// station can track only one of them.
    pub overlaps: Vec<usize>,
    /// Look angles (`track_step_s`): time, azimuth, elevation, range, range rate, Doppler.
    #[schema(value_type = Option<Vec<Object>>)]
    pub track: Option<serde_json::Value>,
}

#[derive(Serialize, ToSchema)]
pub struct ScheduleOut {
    pub from_utc: String,
    pub hours: f64,
    /// Satellites left out because they have no TLE.
    pub without_tle: Vec<i64>,
    pub passes: Vec<ScheduledPass>,
}

/// A satellite with its orbit and waiting packages' validity windows.
struct Target {
    id: i64,
    name: String,
    norad_id: Option<i64>,
    tle: Tle,
    /// (uplink id, valid_from, valid_until) [unix s].
    waiting: Vec<(i64, i64, i64)>,
}

/// Every pass of every satellite (with a TLE) over every station within the window, sorted by
/// AOS; with `Accept: text/calendar` (or `format=ics`) an iCalendar of one VEVENT per pass.
#[utoipa::path(get, path = "/api/v1/schedule", params(ScheduleQuery), responses((status = 200, description = "the passes sorted by AOS (JSON), or an iCalendar with `Accept: text/calendar` or `format=ics`", content((ScheduleOut = "application/json"), (String = "text/calendar"))), (status = 422, body = Problem)), extensions(("x-min-role" = json!("viewer"))))]
pub async fn schedule(
    State(s): State<AppState>,
    _user: Require<Viewer>,
    Query(q): Query<ScheduleQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let hours = q.hours.unwrap_or(DEFAULT_HOURS);
    if !(hours.is_finite() && hours > 0.0 && hours <= MAX_HOURS) {
        return Err(ApiError::unprocessable(format!(
            "`hours` must be above 0 and at most {MAX_HOURS}"
        ))
        .field("hours"));
    }
    let step = q.track_step_s;
    if step.is_some_and(|st| !(st.is_finite() && TRACK_STEP_S.contains(&st))) {
        return Err(ApiError::unprocessable("`track_step_s` must be 1–600").field("track_step_s"));
    }
    let ics = match q.format.as_deref() {
        None | Some("json") => headers
            .get(header::ACCEPT)
            .and_then(|v| v.to_str().ok())
            .is_some_and(|a| a.contains("text/calendar")),
        Some("ics") => true,
        Some(f) => {
            return Err(
                ApiError::unprocessable(format!("unknown format `{f}` (json, ics)"))
                    .field("format"),
            )
        }
    };
    let from = match &q.from {
        Some(f) => {
            parse_utc(f).map_err(|e| ApiError::unprocessable(e.to_string()).field("from"))?
        }
        // Whole seconds, so that `from_utc` names the very start the passes were predicted from.
        None => chrono::SubsecRound::trunc_subsecs(chrono::Utc::now(), 0),
    };
    let page = Page {
        limit: MAX_OBJECTS,
        after: None,
        from: None,
        to: None,
    };
    let mut sats = db::satellites::list(&s.pool, &page).await?;
    sats.retain(|r| q.satellite_id.is_none_or(|id| id == r.id));
    let mut stations = db::stations::list(&s.pool, &page).await?;
    stations.retain(|r| q.station_id.is_none_or(|id| id == r.id));
    if sats.len() as i64 > MAX_OBJECTS || stations.len() as i64 > MAX_OBJECTS {
        return Err(ApiError::unprocessable(format!(
            "more than {MAX_OBJECTS} satellites or stations: name one with `satellite_id` or `station_id`"
        )));
    }
    let pair_hours = (sats.len() * stations.len()) as f64 * hours;
    if pair_hours > MAX_PAIR_HOURS {
        return Err(ApiError::unprocessable(format!(
            "{} satellites × {} stations × {hours} h is more than {MAX_PAIR_HOURS} pair-hours: shorten `hours` or name a satellite or station",
            sats.len(),
            stations.len()
        ))
        .field("hours"));
    }
    let (targets, without_tle) = targets_of(&s.pool, sats).await?;
    let passes =
        tokio::task::spawn_blocking(move || predict_all(&targets, &stations, &from, hours, step))
            .await
            .map_err(ApiError::internal)??;
    if ics {
        let body = to_icalendar(&passes, &chrono::Utc::now());
        return Ok((
            [
                (header::CONTENT_TYPE, "text/calendar; charset=utf-8"),
                (
                    header::CONTENT_DISPOSITION,
                    "attachment; filename=\"magops-schedule.ics\"",
                ),
            ],
            body,
        )
            .into_response());
    }
    Ok(Json(ScheduleOut {
        from_utc: format_utc(&from),
        hours,
        without_tle,
        passes,
    })
    .into_response())
}

/// Each satellite with its newest TLE and the approved packages waiting to go up (id, valid
/// from and until, Unix s); the ids of those without a TLE, which have no passes.
async fn targets_of(
    pool: &db::Pool,
    sats: Vec<db::satellites::SatelliteRow>,
) -> ApiResult<(Vec<Target>, Vec<i64>)> {
    let mut targets = Vec::new();
    let mut without_tle = Vec::new();
    for sat in sats {
        let Some(row) = db::tles::newest(pool, sat.id).await? else {
            without_tle.push(sat.id);
            continue;
        };
        let tle = row.parse()?;
        let approved = Page {
            limit: 100,
            after: None,
            from: None,
            to: None,
        };
        let waiting = db::uplinks::list(pool, sat.id, Some(UplinkState::Approved), &approved)
            .await?
            .into_iter()
            .filter_map(|u| {
                let f = Fields::decode(&u.package).ok()?;
                Some((
                    u.id,
                    i64::from(f.valid_from_unix_s),
                    i64::from(f.valid_until_unix_s),
                ))
            })
            .collect();
        targets.push(Target {
            id: sat.id,
            name: sat.name,
            norad_id: sat.norad_id,
            tle,
            waiting,
        });
    }
    Ok((targets, without_tle))
}

/// The passes of every pair, sorted by AOS (then station, satellite), with their overlaps at
/// one station and the packages waiting for each.
fn predict_all(
    targets: &[Target],
    stations: &[db::stations::StationRow],
    from: &chrono::DateTime<chrono::Utc>,
    hours: f64,
    step: Option<f64>,
) -> ApiResult<Vec<ScheduledPass>> {
    let mut out = Vec::new();
    for t in targets {
        for st in stations {
            let station = Station {
                lat_deg: st.lat_deg,
                lon_deg: st.lon_deg,
                alt_m: st.alt_m,
                min_elevation_deg: st.min_elevation_deg,
            };
            for p in predict_passes(&t.tle, &station, from, hours)? {
                let (Ok(aos), Ok(los)) = (parse_utc(&p.aos_utc), parse_utc(&p.los_utc)) else {
                    continue;
                };
                let track = match step {
                    Some(step) => Some(
                        serde_json::to_value(pass_track(
                            &t.tle,
                            &station,
                            &aos,
                            &los,
                            step,
                            DOWNLINK_HZ,
                        )?)
                        .map_err(ApiError::internal)?,
                    ),
                    None => None,
                };
                let uplinks_waiting = t
                    .waiting
                    .iter()
                    .filter(|(_, vf, vu)| *vf <= los.timestamp() && *vu >= aos.timestamp())
                    .map(|(id, _, _)| *id)
                    .collect();
                out.push(ScheduledPass {
                    satellite_id: t.id,
                    satellite: t.name.clone(),
                    norad_id: t.norad_id,
                    station_id: st.id,
                    station: st.name.clone(),
                    aos_utc: p.aos_utc,
                    tca_utc: p.tca_utc,
                    los_utc: p.los_utc,
                    max_elevation_deg: p.max_elevation_deg,
                    aos_azimuth_deg: p.aos_azimuth_deg,
                    los_azimuth_deg: p.los_azimuth_deg,
                    duration_s: p.duration_s,
                    partial: p.partial,
                    uplinks_waiting,
                    overlaps: Vec::new(),
                    track,
                });
            }
        }
    }
    // RFC 3339 UTC text of one format sorts as time.
    out.sort_by(|a, b| {
        (a.aos_utc.as_str(), a.station_id, a.satellite_id).cmp(&(
            b.aos_utc.as_str(),
            b.station_id,
            b.satellite_id,
        ))
    });
    mark_overlaps(&mut out);
    Ok(out)
}

/// Marks, for each pass, the other passes at the same station whose [AOS, LOS] intersects its
/// own (sorted by AOS, so only later passes starting before this one's LOS can overlap).
fn mark_overlaps(passes: &mut [ScheduledPass]) {
    for i in 0..passes.len() {
        for j in i + 1..passes.len() {
            if passes[j].aos_utc >= passes[i].los_utc {
                break;
            }
            if passes[j].station_id == passes[i].station_id {
                passes[i].overlaps.push(j);
                passes[j].overlaps.push(i);
            }
        }
    }
}

/// RFC 5545 basic UTC form: `20261217T073000Z`.
fn ics_time(rfc3339: &str) -> String {
    parse_utc(rfc3339)
        .map(|t| t.format("%Y%m%dT%H%M%SZ").to_string())
        .unwrap_or_default()
}

/// RFC 5545 §3.3.11 TEXT escaping (backslash, semicolon, comma, newline) with control
/// characters dropped.
fn ics_text(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            ';' => out.push_str("\\;"),
            ',' => out.push_str("\\,"),
            '\n' => out.push_str("\\n"),
            c if c.is_control() => {}
            c => out.push(c),
        }
    }
    out
}

/// RFC 5545 §3.1: content lines of at most 75 octets, folded with CRLF and one space, never
/// inside a UTF-8 sequence.
fn fold(line: &str, out: &mut String) {
    let mut used = 0;
    for c in line.chars() {
        let n = c.len_utf8();
        if used + n > 75 {
            out.push_str("\r\n ");
            used = 1;
        }
        out.push(c);
        used += n;
    }
    out.push_str("\r\n");
}

/// The schedule as an iCalendar (RFC 5545): one VEVENT per pass, UID stable across requests
/// (satellite, station and AOS to the second), so that a subscribed calendar updates in place.
fn to_icalendar(passes: &[ScheduledPass], now: &chrono::DateTime<chrono::Utc>) -> String {
    let mut out = String::new();
    let stamp = now.format("%Y%m%dT%H%M%SZ").to_string();
    for l in [
        "BEGIN:VCALENDAR",
        "VERSION:2.0",
        "PRODID:-//MagOps//Pass schedule//EN",
        "CALSCALE:GREGORIAN",
        "METHOD:PUBLISH",
    ] {
        fold(l, &mut out);
    }
    for p in passes {
        let aos = ics_time(&p.aos_utc);
        fold("BEGIN:VEVENT", &mut out);
        fold(
            &format!("UID:{aos}-sat{}-st{}@magops", p.satellite_id, p.station_id),
            &mut out,
        );
        fold(&format!("DTSTAMP:{stamp}"), &mut out);
        fold(&format!("DTSTART:{aos}"), &mut out);
        fold(&format!("DTEND:{}", ics_time(&p.los_utc)), &mut out);
        let waiting = if p.uplinks_waiting.is_empty() {
            String::new()
        } else {
            format!(" (uplink {:?} waiting)", p.uplinks_waiting)
        };
        fold(
            &format!(
                "SUMMARY:{}",
                ics_text(&format!(
                    "{} over {}, max {:.0}°{waiting}",
                    p.satellite, p.station, p.max_elevation_deg
                ))
            ),
            &mut out,
        );
        fold(&format!("LOCATION:{}", ics_text(&p.station)), &mut out);
        fold(
            &format!(
                "DESCRIPTION:{}",
                ics_text(&format!(
                    "AOS {} az {:.0}°, TCA {}, LOS {} az {:.0}°, {:.0} s{}",
                    p.aos_utc,
                    p.aos_azimuth_deg,
                    p.tca_utc,
                    p.los_utc,
                    p.los_azimuth_deg,
                    p.duration_s,
                    if p.overlaps.is_empty() {
                        ""
                    } else {
                        "; overlaps another pass at this station"
                    }
                ))
            ),
            &mut out,
        );
        fold("TRANSP:TRANSPARENT", &mut out);
        fold("END:VEVENT", &mut out);
    }
    fold("END:VCALENDAR", &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pass(station_id: i64, aos: &str, los: &str) -> ScheduledPass {
        ScheduledPass {
            satellite_id: 1,
            satellite: "S".into(),
            norad_id: None,
            station_id,
            station: "st".into(),
            aos_utc: aos.into(),
            tca_utc: aos.into(),
            los_utc: los.into(),
            max_elevation_deg: 10.0,
            aos_azimuth_deg: 0.0,
            los_azimuth_deg: 0.0,
            duration_s: 60.0,
            partial: false,
            uplinks_waiting: vec![],
            overlaps: vec![],
            track: None,
        }
    }

    #[test]
    fn overlaps_are_marked_only_at_the_same_station() {
        let mut p = vec![
            pass(1, "2026-12-17T10:00:00Z", "2026-12-17T10:10:00Z"),
            pass(2, "2026-12-17T10:05:00Z", "2026-12-17T10:15:00Z"),
            pass(1, "2026-12-17T10:09:59Z", "2026-12-17T10:20:00Z"),
            pass(1, "2026-12-17T10:20:00Z", "2026-12-17T10:30:00Z"),
        ];
        mark_overlaps(&mut p);
        assert_eq!(p[0].overlaps, vec![2]);
        assert!(p[1].overlaps.is_empty());
        // Touching at LOS = AOS is not an overlap.
        assert_eq!(p[2].overlaps, vec![0]);
        assert!(p[3].overlaps.is_empty());
    }

    #[test]
    fn icalendar_lines_are_folded_escaped_and_crlf() {
        let mut p = pass(1, "2026-12-17T10:00:00Z", "2026-12-17T10:10:00Z");
        p.station = "Samara; a very long station name, with commas and a\nnewline ".repeat(3);
        let now = parse_utc("2026-12-17T09:00:00Z").unwrap();
        let ics = to_icalendar(&[p], &now);
        assert!(ics.starts_with("BEGIN:VCALENDAR\r\nVERSION:2.0\r\n"));
        assert!(ics.ends_with("END:VCALENDAR\r\n"));
        assert!(ics.contains("DTSTART:20261217T100000Z\r\n"));
        assert!(ics.contains("DTEND:20261217T101000Z\r\n"));
        assert!(ics.contains("UID:20261217T100000Z-sat1-st1@magops\r\n"));
        for line in ics.split("\r\n") {
            assert!(line.len() <= 75, "{line:?} is longer than 75 octets");
            assert!(!line.contains('\n'));
        }
        let unfolded = ics.replace("\r\n ", "");
        assert!(unfolded.contains(
            "LOCATION:Samara\\; a very long station name\\, with commas and a\\nnewline"
        ));
    }
}
