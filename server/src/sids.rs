//! Frames live, over SiDS (Simple Downlink Share Convention, v0.9, S. Dombrovski, University of
//! Würzburg, 2015; the form fields SatNOGS and gr-satellites send: `noradID`, `source`,
//! `timestamp`, `frame` (hex), `locator` (`longLat`), `longitude`, `latitude`). A frame joins
//! its satellite's open pass, or opens a new one after a gap of more than [`PASS_GAP`]; a frame
//! heard by several stations is stored once, with every reception. A pass closes
//! [`PASS_GAP`] after its last frame: its extended beacons become samples and a run is queued.
use crate::db::Pool;
use crate::db::{self, audit, Tx};
use crate::error::{ApiError, ApiResult};
use crate::ingest::parse_frames;
use crate::radio::containers::FrameFormat;
use crate::radio::Callsign;
use chrono::{DateTime, Utc};
use estimator::time::{format_utc, parse_utc};
use serde::Deserialize;

/// A pass closes this long after its last frame (and a later frame opens a new one).
pub const PASS_GAP: chrono::Duration = chrono::Duration::minutes(10);
/// Longest frame taken [bytes] (an AX.25 frame of SiriusSat is at most 256).
pub const MAX_FRAME_BYTES: usize = 512;

/// The SiDS form. The schema states what [`SidsForm::validated`] takes.
#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "camelCase")]
pub struct SidsForm {
    /// 1–999999999.
    #[serde(rename = "noradID")]
    #[schema(pattern = r"^\s*0*[1-9][0-9]{0,8}\s*$")]
    pub norad_id: String,
    /// The receiving station's callsign (1–6 letters or digits, optional -SSID 0–15).
    #[schema(pattern = r"^\s*[A-Za-z0-9]{1,6}(-([0-9]|1[0-5]))?\s*$")]
    pub source: String,
    /// When the frame was received (RFC 3339).
    #[schema(format = DateTime)]
    pub timestamp: String,
    /// The frame as hex (1–512 bytes).
    #[schema(pattern = r"^([0-9A-Fa-f]{2}){1,512}$")]
    pub frame: String,
    /// Only `longLat` (then `longitude` and `latitude`).
    #[serde(default)]
    #[schema(value_type = String, pattern = "^longLat$")]
    pub locator: Option<String>,
    /// Degrees: `12.3456E`, `12.3456W` or signed decimal, at most 180.
    #[serde(default)]
    #[schema(value_type = String, pattern = r"^(-?(180(\.0+)?|(1[0-7][0-9]|[0-9]{1,2})(\.[0-9]+)?)|(180(\.0+)?|(1[0-7][0-9]|[0-9]{1,2})(\.[0-9]+)?)[EWew])$")]
    pub longitude: Option<String>,
    /// Degrees: `12.3456N`, `12.3456S` or signed decimal, at most 90.
    #[serde(default)]
    #[schema(value_type = String, pattern = r"^(-?(90(\.0+)?|[0-8]?[0-9](\.[0-9]+)?)|(90(\.0+)?|[0-8]?[0-9](\.[0-9]+)?)[NSns])$")]
    pub latitude: Option<String>,
}

/// `12.3456E`, `12.3456W`, or a signed decimal; `None` for anything else.
pub fn coordinate(text: &str, positive: char, negative: char, limit: f64) -> Option<f64> {
    let t = text.trim();
    let (number, sign) = match t.chars().last()? {
        c if c.eq_ignore_ascii_case(&positive) => (&t[..t.len() - 1], 1.0),
        c if c.eq_ignore_ascii_case(&negative) => (&t[..t.len() - 1], -1.0),
        _ => (t, 1.0),
    };
    let v = number.trim().parse::<f64>().ok()? * sign;
    (v.is_finite() && v.abs() <= limit).then_some(v)
}

/// A validated SiDS frame.
pub struct Frame {
    pub norad_id: i64,
    pub source: String,
    pub time: DateTime<Utc>,
    pub bytes: Vec<u8>,
    pub latitude: Option<f64>,
    pub longitude: Option<f64>,
}

impl SidsForm {
    /// 422 naming the form field that does not hold.
    pub fn validated(self) -> ApiResult<Frame> {
        let bad = |field: &str, why: String| ApiError::unprocessable(why).field(field.to_string());
        let norad_id = self
            .norad_id
            .trim()
            .parse::<i64>()
            .ok()
            .filter(|n| (1..=999_999_999).contains(n))
            .ok_or_else(|| bad("noradID", format!("`{}` is not a NORAD id", self.norad_id)))?;
        let source = Callsign::parse(&self.source)
            .map_err(|e| bad("source", e))?
            .to_string();
        let time = parse_utc(self.timestamp.trim()).map_err(|e| bad("timestamp", e.to_string()))?;
        let hex: String = self.frame.chars().filter(|c| !c.is_whitespace()).collect();
        let bytes = hex::decode(&hex).map_err(|e| bad("frame", format!("not hex: {e}")))?;
        if bytes.is_empty() || bytes.len() > MAX_FRAME_BYTES {
            return Err(bad(
                "frame",
                format!("{} bytes; a frame has 1–{MAX_FRAME_BYTES}", bytes.len()),
            ));
        }
        let longitude = match self.longitude.as_deref() {
            Some(t) => Some(
                coordinate(t, 'E', 'W', 180.0)
                    .ok_or_else(|| bad("longitude", format!("`{t}` is not a longitude")))?,
            ),
            None => None,
        };
        let latitude = match self.latitude.as_deref() {
            Some(t) => Some(
                coordinate(t, 'N', 'S', 90.0)
                    .ok_or_else(|| bad("latitude", format!("`{t}` is not a latitude")))?,
            ),
            None => None,
        };
        if self.locator.as_deref().is_some_and(|l| l != "longLat") {
            return Err(bad("locator", "only `longLat` is understood".into()));
        }
        Ok(Frame {
            norad_id,
            source,
            time,
            bytes,
            latitude,
            longitude,
        })
    }
}

/// What taking a frame did.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Taken {
    pub pass_id: i64,
    pub frame_index: i64,
    /// Another station's copy of a frame already stored: only the reception was added.
    pub duplicate: bool,
    /// `extended_beacon`, `all_zero_sensors`, `beacon` or `error`.
    pub kind: String,
}

/// Takes one frame in one write transaction. A live pass never spans more than `max_span_s`
/// (the upload limit): frames that keep coming open a new pass then, so that no pass, and no
/// run, grows without bound.
pub async fn take(pool: &Pool, user: i64, f: &Frame, max_span_s: f64) -> ApiResult<Taken> {
    let mut tx = db::begin_write(pool).await?;
    let sat: i64 = sqlx::query_scalar("SELECT id FROM satellites WHERE norad_id = $1")
        .bind(f.norad_id)
        .fetch_optional(&mut *tx)
        .await?
        .ok_or_else(|| {
            ApiError::unprocessable(format!("no satellite has NORAD id {}", f.norad_id))
                .field("noradID")
        })?;
    let at = format_utc(&f.time);
    let pass = open_pass(&mut tx, sat, user, &f.time, max_span_s).await?;
    let existing: Option<(i64, String)> =
        sqlx::query_as("SELECT idx, kind FROM frames WHERE pass_id = $1 AND raw = $2")
            .bind(pass)
            .bind(&f.bytes)
            .fetch_optional(&mut *tx)
            .await?;
    let (index, kind, duplicate) = match existing {
        Some((idx, kind)) => (idx, kind, true),
        None => {
            let idx: i64 = sqlx::query_scalar("SELECT count(*) FROM frames WHERE pass_id = $1")
                .bind(pass)
                .fetch_one(&mut *tx)
                .await?;
            let line = hex::encode_upper(&f.bytes);
            let (kind, error, decoded) = match parse_frames(FrameFormat::Ax25Hex, line.as_bytes()) {
                Ok((_, mut reports, _)) => {
                    let r = reports.remove(0);
                    (r.kind, r.error, r.decoded)
                }
                Err(e) => ("error".to_string(), Some(e.0.detail.clone()), None),
            };
            let row = db::passes::FrameRow {
                idx,
                received_utc: Some(at.clone()),
                kind: kind.clone(),
                error,
                decoded: decoded.map(|d| d.to_string()),
                raw: f.bytes.clone(),
            };
            db::passes::insert_frame(&mut tx, pass, &row).await?;
            (idx, kind, false)
        }
    };
    sqlx::query("INSERT INTO sids_receptions (pass_id, frame_idx, source, timestamp, latitude, longitude, received_at) VALUES ($1, $2, $3, $4, $5, $6, $7)")
        .bind(pass)
        .bind(index)
        .bind(&f.source)
        .bind(&at)
        .bind(f.latitude)
        .bind(f.longitude)
        .bind(db::now())
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(Taken {
        pass_id: pass,
        frame_index: index,
        duplicate,
        kind,
    })
}

/// The satellite's pass that `time` belongs to: the open one whose frames reach within
/// [`PASS_GAP`] of it, or a new one.
async fn open_pass(
    tx: &mut Tx<'_>,
    sat: i64,
    user: i64,
    time: &DateTime<Utc>,
    max_span_s: f64,
) -> ApiResult<i64> {
    let (at, from) = (format_utc(time), format_utc(&(*time - PASS_GAP)));
    let until = format_utc(&(*time + PASS_GAP));
    let span = chrono::Duration::milliseconds((max_span_s * 1e3) as i64);
    let (earliest, latest) = (format_utc(&(*time - span)), format_utc(&(*time + span)));
    let open: Option<i64> = sqlx::query_scalar("SELECT id FROM passes WHERE satellite_id = $1 AND format = 'sids' AND live_until IS NOT NULL AND end_utc >= $2 AND start_utc <= $3 AND start_utc >= $4 AND end_utc <= $5 ORDER BY id DESC LIMIT 1")
        .bind(sat)
        .bind(&from)
        .bind(&until)
        .bind(&earliest)
        .bind(&latest)
        .fetch_optional(&mut **tx)
        .await?;
    if let Some(id) = open {
        sqlx::query("UPDATE passes SET start_utc = CASE WHEN start_utc <= $1 THEN start_utc ELSE $1 END, end_utc = CASE WHEN end_utc >= $1 THEN end_utc ELSE $1 END, live_until = CASE WHEN live_until >= $2 THEN live_until ELSE $2 END WHERE id = $3")
            .bind(&at)
            .bind(&until)
            .bind(id)
            .execute(&mut **tx)
            .await?;
        return Ok(id);
    }
    let id: i64 = sqlx::query_scalar("INSERT INTO passes (satellite_id, format, start_utc, end_utc, samples, has_gyro, has_dipole, extra_columns, created_by, created_at, live_until) VALUES ($1, 'sids', $2, $3, 0, 0, 0, '[]', $4, $5, $6) RETURNING id")
        .bind(sat)
        .bind(&at)
        .bind(&at)
        .bind(user)
        .bind(db::now())
        .bind(&until)
        .fetch_one(&mut **tx)
        .await?;
    audit(
        tx,
        Some(user),
        "pass.live",
        &format!("pass/{id}"),
        Some("opened by a SiDS frame"),
    )
    .await?;
    Ok(id)
}

/// Closes every live pass whose `live_until` is before `now`: its extended beacons become its
/// samples (in onboard-time order, one per time) and, when there are any, a run is queued.
/// Each frame's reception time is its earliest `timestamp` over the stations that heard it;
/// from them and the frames' on-board times comes the clock offset (stored with the pass) that
/// times the samples, as for an upload. A pass whose offset did not hold still gets no run.
/// Returns the passes closed.
pub async fn close_due(pool: &Pool, now: DateTime<Utc>, max_queued: i64) -> ApiResult<Vec<i64>> {
    let due: Vec<(i64, Option<i64>)> = sqlx::query_as(
        "SELECT id, created_by FROM passes WHERE live_until IS NOT NULL AND live_until < $1",
    )
    .bind(format_utc(&now))
    .fetch_all(pool)
    .await?;
    let mut closed = Vec::new();
    for (pass, user) in due {
        let raws: Vec<(Vec<u8>, Option<String>)> = sqlx::query_as(
            "SELECT f.raw, coalesce((SELECT min(r.timestamp) FROM sids_receptions r WHERE r.pass_id = f.pass_id AND r.frame_idx = f.idx), f.received_utc) FROM frames f WHERE f.pass_id = $1 ORDER BY f.idx",
        )
        .bind(pass)
        .fetch_all(pool)
        .await?;
        // ax25-hex lines led by their reception time, as an upload would give them.
        let lines: String = raws
            .iter()
            .map(|(raw, at)| match at {
                Some(at) => format!("{at} {}\n", hex::encode_upper(raw)),
                None => hex::encode_upper(raw) + "\n",
            })
            .collect();
        let (telemetry, clock) = parse_frames(FrameFormat::Ax25Hex, lines.as_bytes())
            .map(|(t, _, c)| (t, c))
            .unwrap_or_default();
        let mut tx = db::begin_write(pool).await?;
        // Another instance may have closed it since the list was read: the write lock makes
        // this check and the close one step.
        let still_live: Option<i64> = sqlx::query_scalar(
            "SELECT id FROM passes WHERE id = $1 AND live_until IS NOT NULL AND live_until < $2",
        )
        .bind(pass)
        .bind(format_utc(&now))
        .fetch_optional(&mut *tx)
        .await?;
        if still_live.is_none() {
            continue;
        }
        db::passes::insert_samples(&mut tx, pass, &telemetry.samples).await?;
        let (first, last) = (telemetry.samples.first(), telemetry.samples.last());
        sqlx::query("UPDATE passes SET live_until = NULL, samples = $1, has_gyro = $2, start_utc = coalesce($3, start_utc), end_utc = coalesce($4, end_utc) WHERE id = $5")
            .bind(telemetry.samples.len() as i64)
            .bind(i64::from(telemetry.has_gyro))
            .bind(first.map(|s| format_utc(&s.time)))
            .bind(last.map(|s| format_utc(&s.time)))
            .bind(pass)
            .execute(&mut *tx)
            .await?;
        db::passes::set_clock(&mut tx, pass, clock.as_ref()).await?;
        let mut detail = format!("{} frames, {} samples", raws.len(), telemetry.samples.len());
        if let Some(c) = &clock {
            detail += &format!(
                ", on-board clock offset {:.1} s ± {:.1} s over {} frames",
                c.offset_s, c.spread_s, c.frames
            );
        }
        audit(
            &mut tx,
            None,
            "pass.closed",
            &format!("pass/{pass}"),
            Some(&detail),
        )
        .await?;
        let steady = crate::domain::clock::check_run(pass, clock.as_ref());
        if let Err(e) = &steady {
            tracing::warn!("live pass {pass} closed without a run: {}", e.0.detail);
        }
        if !telemetry.samples.is_empty() && steady.is_ok() {
            match crate::jobs::create_run(
                &mut tx,
                pass,
                None,
                estimator::pipeline::Options::default(),
                user,
                max_queued,
            )
            .await
            {
                Ok(_) => {}
                Err(e) => tracing::warn!("live pass {pass} closed without a run: {}", e.0.detail),
            }
        }
        tx.commit().await?;
        closed.push(pass);
    }
    Ok(closed)
}
