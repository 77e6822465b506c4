//! Frames live, over SiDS (Simple Downlink Share Convention, v0.9, S. Dombrovski, University of
//! Würzburg, 2015; the form fields SatNOGS and gr-satellites send: `noradID`, `source`,
//! `timestamp`, `frame` (hex), `locator` (`longLat`), `longitude`, `latitude`). A frame joins
//! its satellite's open pass, or opens a new one after a gap of more than [`PASS_GAP`]; a frame
//! heard by several stations is stored once, with every reception, when received within
//! [`SAME_FRAME_WITHIN`] of its first reception (equal bytes further apart are two beacons).
//! A pass closes [`PASS_GAP`] after its last frame, counted from the later of its reception and
//! its arrival here (so a station that posts its frames late, or a backfill posted frame by
//! frame, is not split into passes), arrivals counting only within `max_span_s` of the pass's
//! opening: its extended beacons become samples and a run is queued.
//!
//! A station's token is the least trusted credential, on a remote receiver, so what it can
//! cost is bounded ([`LiveLimits`]): reception times within a window of now, a rate per station,
//! a cap on the live passes it holds open per satellite, readings within the upload limits,
//! and the runs of the passes it opens under a quota of its own, not its issuer's.
use crate::app::{AppError, AppResult};
use crate::config::Config;
use crate::db::Pool;
use crate::db::{self, audit, Tx};
use crate::domain::RuleError;
use crate::ingest::parse_frames;
use crate::radio::containers::FrameFormat;
use crate::radio::Callsign;
use chrono::{DateTime, Utc};
use estimator::time::{format_utc, parse_utc};

/// A pass closes this long after its last frame, in reception or arrival time, whichever is
/// later; a frame heard (reception time) further than this from a pass's frames opens a new one.
pub const PASS_GAP: chrono::Duration = chrono::Duration::minutes(10);
/// Longest frame taken [bytes] (an AX.25 frame of SiriusSat is at most 256).
pub const MAX_FRAME_BYTES: usize = 512;
/// Longest `source` [characters] (a callsign, or a station's name).
pub const MAX_SOURCE_CHARS: usize = 64;
/// Byte-identical frames are one frame (heard by several stations, or posted twice) only when
/// received at most this far from the frame's first reception: receivers' clocks and their decoders'
/// latency differ by a second or two, while a satellite repeating an unchanged beacon (an
/// all-zero one, say) repeats it tens of seconds later, and each repeat is a beacon of its own.
pub const SAME_FRAME_WITHIN: chrono::Duration = chrono::Duration::seconds(5);

/// The SiDS form's fields as received; [`SidsForm::validated`] checks them.
#[derive(Debug, Clone)]
pub struct SidsForm {
    /// 1–999999999.
    pub norad_id: String,
    /// The receiving station: its callsign (1–6 letters or digits, optional -SSID 0–15, as
    /// gr-satellites sends it) or a station's name (as the SatNOGS network sends it), at most
    /// [`MAX_SOURCE_CHARS`] printable characters.
    pub source: String,
    /// When the frame was received: RFC 3339, or without a zone (read as UTC).
    pub timestamp: String,
    /// The frame as hex (1–512 bytes).
    pub frame: String,
    /// Only `longLat` (then `longitude` and `latitude`).
    pub locator: Option<String>,
    /// Degrees: `12.3456E`, `12.3456W` or signed decimal, at most 180.
    pub longitude: Option<String>,
    /// Degrees: `12.3456N`, `12.3456S` or signed decimal, at most 90.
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

/// A reception time: RFC 3339, or a date and time without a zone, read as UTC (SatNOGS and
/// gr-satellites mean UTC; gr-satellites writes `…T10:00Z`, without seconds, when the time
/// falls on a whole second).
pub fn reception_time(text: &str) -> Result<DateTime<Utc>, String> {
    let t = text.trim();
    if let Ok(at) = parse_utc(t) {
        return Ok(at);
    }
    let naive = t.strip_suffix(['Z', 'z']).unwrap_or(t);
    [
        "%Y-%m-%dT%H:%M:%S%.f",
        "%Y-%m-%d %H:%M:%S%.f",
        "%Y-%m-%dT%H:%M",
    ]
    .iter()
    .find_map(|f| chrono::NaiveDateTime::parse_from_str(naive, f).ok())
    .map(|n| n.and_utc())
    .ok_or_else(|| {
        format!("`timestamp` `{t}` is not a time: RFC 3339, or `YYYY-MM-DDTHH:MM:SS[.fff]` in UTC")
    })
}

/// Whether `source` names the station whose callsign is `callsign` and whose name is `name`:
/// the callsign with or without an SSID on either side (`R2TST-1` is station `R2TST`'s, as is
/// `R2TST` station `R2TST-2`'s), or the name (letter case and surrounding space aside).
pub fn names_station(source: &str, callsign: Option<&str>, name: &str) -> bool {
    let source = source.trim();
    let by_call = callsign.is_some_and(|call| {
        Callsign::parse(source).is_ok_and(|s| {
            s.base()
                .eq_ignore_ascii_case(Callsign::lenient(call).base())
        })
    });
    by_call || source.to_lowercase() == name.trim().to_lowercase()
}

/// The station named `name` (letter case aside), if there is one: (id, name).
pub async fn station_named(pool: &Pool, name: &str) -> AppResult<Option<(i64, String)>> {
    let rows = db::live::stations_named(pool, name.trim()).await?;
    // SQLite's lower() folds ASCII only: the comparison in full is done here.
    let want = name.trim().to_lowercase();
    Ok(rows
        .into_iter()
        .find(|(_, n)| n.trim().to_lowercase() == want))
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
    pub fn validated(self) -> AppResult<Frame> {
        let bad = |field: &str, why: String| RuleError::invalid(why).field(field.to_string());
        let norad_id = self
            .norad_id
            .trim()
            .parse::<i64>()
            .ok()
            .filter(|n| (1..=999_999_999).contains(n))
            .ok_or_else(|| bad("noradID", format!("`{}` is not a NORAD id", self.norad_id)))?;
        let source = self.source.trim().to_string();
        if source.is_empty()
            || source.chars().count() > MAX_SOURCE_CHARS
            || source.chars().any(char::is_control)
        {
            return Err(bad(
                "source",
                format!("`source` must be 1–{MAX_SOURCE_CHARS} printable characters: a callsign or a station's name"),
            ).into());
        }
        let time = reception_time(&self.timestamp).map_err(|e| bad("timestamp", e))?;
        let hex: String = self.frame.chars().filter(|c| !c.is_whitespace()).collect();
        let bytes = hex::decode(&hex).map_err(|e| bad("frame", format!("not hex: {e}")))?;
        if bytes.is_empty() || bytes.len() > MAX_FRAME_BYTES {
            return Err(bad(
                "frame",
                format!("{} bytes; a frame has 1–{MAX_FRAME_BYTES}", bytes.len()),
            )
            .into());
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
            return Err(bad("locator", "only `longLat` is understood".into()).into());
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
#[derive(Debug)]
pub struct Taken {
    pub pass_id: i64,
    pub frame_index: i64,
    /// Another station's copy of a frame already stored: only the reception was added.
    pub duplicate: bool,
    /// `extended_beacon`, `all_zero_sensors`, `beacon` or `error`.
    pub kind: String,
}

/// What bounds the frames one sender may post (from the configuration).
#[derive(Debug, Clone, Copy)]
pub struct LiveLimits {
    /// Longest span of a pass [s] (the upload limit).
    pub max_span_s: f64,
    /// How far from now a reception time may be; `None`: any.
    pub time_window: Option<chrono::Duration>,
    /// Frames one station may post per minute (operators are not limited: they may upload
    /// whole files anyway).
    pub frames_per_minute: u32,
    /// Live passes one sender may hold open per satellite.
    pub open_passes: i64,
}

impl LiveLimits {
    pub fn of(config: &Config) -> Self {
        Self {
            max_span_s: config.max_pass_span_s,
            time_window: config.sids_time_window,
            frames_per_minute: config.sids_frames_per_minute,
            open_passes: config.sids_open_passes,
        }
    }
}

/// Who posts a frame: the user it is recorded under (a station token's issuer), and the
/// station when a station's own token posts it.
#[derive(Debug, Clone, Copy)]
pub struct Sender {
    pub user: i64,
    pub station: Option<i64>,
}

/// The window of the rate limit.
const RATE_WINDOW: chrono::Duration = chrono::Duration::minutes(1);

/// Decodes one frame as an upload would, refusing (422 naming `frame`) readings no sensor
/// gives, as [`crate::ingest::check_limits`] refuses them in an upload: (kind, error, decoded).
fn decode(bytes: &[u8]) -> AppResult<(String, Option<String>, Option<serde_json::Value>)> {
    let line = hex::encode_upper(bytes);
    match parse_frames(FrameFormat::Ax25Hex, line.as_bytes()) {
        Ok((telemetry, mut reports, _)) => {
            if let Some((_, column, reason)) = telemetry.first_unphysical() {
                return Err(RuleError::invalid(format!(
                    "the frame's extended beacon reads {column} {reason}"
                ))
                .field("frame")
                .into());
            }
            let r = reports.remove(0);
            Ok((r.kind, r.error, r.decoded))
        }
        Err(e) => Ok(("error".to_string(), Some(e.detail.clone()), None)),
    }
}

/// Takes one frame in one write transaction. A live pass never spans more than
/// `limits.max_span_s` (the upload limit): frames that keep coming open a new pass then, so
/// that no pass, and no run, grows without bound. Refused: a reception time outside the window
/// (422 naming `timestamp`), a reading no sensor gives (422 naming `frame`), a station past its
/// rate, or a frame that would open a live pass beyond the sender's cap (429 with
/// `Retry-After`). The checks run under the write lock, so that concurrent posts cannot pass
/// them together.
pub async fn take(pool: &Pool, who: Sender, f: &Frame, limits: &LiveLimits) -> AppResult<Taken> {
    let now = Utc::now();
    if let Some(window) = limits.time_window {
        if (f.time - now).abs() > window {
            return Err(RuleError::invalid(format!(
                "`timestamp` {} is {:.1} h from now: a reception time must be within ±{:.0} h of the service's clock (MAGOPS_SIDS_TIME_WINDOW_H)",
                format_utc(&f.time),
                (f.time - now).num_seconds() as f64 / 3600.0,
                window.num_seconds() as f64 / 3600.0
            ))
            .field("timestamp").into());
        }
    }
    let (kind, error, decoded) = decode(&f.bytes)?;
    let mut tx = db::begin_write(pool).await?;
    let sat = db::live::satellite_of_norad(&mut tx, f.norad_id)
        .await?
        .ok_or_else(|| {
            RuleError::invalid(format!("no satellite has NORAD id {}", f.norad_id)).field("noradID")
        })?;
    if let Some(station) = who.station {
        check_rate(&mut tx, station, now, limits.frames_per_minute).await?;
    }
    let at = format_utc(&f.time);
    let pass = open_pass(&mut tx, sat, who, &f.time, now, limits).await?;
    // The same bytes are the same frame only when received within SAME_FRAME_WITHIN of the
    // frame's first reception (`received_utc`, fixed when it was stored, so that copies cannot
    // chain a frame along in time); further apart they are another beacon that happens to be
    // equal. Times are stored in one fixed-width form, so text order is time order.
    let existing = db::live::same_frame(
        &mut tx,
        pass,
        &f.bytes,
        &format_utc(&(f.time - SAME_FRAME_WITHIN)),
        &format_utc(&(f.time + SAME_FRAME_WITHIN)),
    )
    .await?;
    let (index, kind, duplicate) = match existing {
        Some((idx, kind)) => (idx, kind, true),
        None => {
            let idx = db::live::frame_count(&mut tx, pass).await?;
            let row = db::passes::FrameRow {
                idx,
                received_utc: Some(at.clone()),
                kind: kind.clone(),
                error,
                decoded: decoded.as_ref().map(|d| d.to_string()),
                raw: f.bytes.clone(),
                time_utc: Some(at.clone()),
            };
            db::passes::insert_frame(&mut tx, pass, &row).await?;
            if let Some(decoded) = &decoded {
                let frame = crate::app::alarms::Checked {
                    frame: idx,
                    time_utc: Some(&at),
                    decoded,
                };
                crate::app::alarms::check_frames(&mut tx, sat, pass, &[frame]).await?;
            }
            (idx, kind, false)
        }
    };
    let reception = db::live::Reception {
        pass,
        frame: index,
        source: &f.source,
        timestamp: &at,
        latitude: f.latitude,
        longitude: f.longitude,
        received_at: &format_utc(&now),
        station: who.station,
    };
    db::live::insert_reception(&mut tx, &reception).await?;
    tx.commit().await?;
    Ok(Taken {
        pass_id: pass,
        frame_index: index,
        duplicate,
        kind,
    })
}

/// 429 when the station's receptions of the last minute reach `per_minute`, with
/// `Retry-After` the time until the oldest of them leaves the window. The receptions are the
/// count, so that every instance on one database shares it.
async fn check_rate(
    tx: &mut Tx<'_>,
    station: i64,
    now: DateTime<Utc>,
    per_minute: u32,
) -> AppResult<()> {
    let since = now - RATE_WINDOW;
    let (n, oldest) = db::live::receptions_since(tx, station, &format_utc(&since)).await?;
    if n < i64::from(per_minute) {
        return Ok(());
    }
    let wait = oldest
        .and_then(|o| parse_utc(&o).ok())
        .map_or(60, |o| (o + RATE_WINDOW - now).num_seconds() + 1);
    Err(RuleError::too_many(
        format!("station {station} posted {n} frames in the last minute; at most {per_minute} (MAGOPS_SIDS_FRAMES_PER_MINUTE)"),
        wait.clamp(1, 60) as u64,
    ).into())
}

/// 429 when `who` already holds `limits.open_passes` live passes of the satellite (a station:
/// passes it posted frames to; an operator: passes it opened), with `Retry-After` the time
/// until the first of them is due to close (the closer runs every minute).
async fn check_open_passes(
    tx: &mut Tx<'_>,
    sat: i64,
    who: Sender,
    time: &DateTime<Utc>,
    now: DateTime<Utc>,
    limits: &LiveLimits,
) -> AppResult<()> {
    let (n, first_due) = match who.station {
        Some(station) => db::live::open_passes_of_station(tx, sat, station).await?,
        None => db::live::open_passes_of_user(tx, sat, who.user).await?,
    };
    if n < limits.open_passes {
        return Ok(());
    }
    let wait = first_due
        .and_then(|d| parse_utc(&d).ok())
        .map_or(60, |d| (d - now).num_seconds().max(0) + 60);
    let whose = who
        .station
        .map_or("you hold".to_string(), |s| format!("station {s} holds"));
    Err(RuleError::too_many(
        format!(
            "{whose} {n} open live passes of satellite {sat}, at most {} (MAGOPS_SIDS_OPEN_PASSES), and this frame at {} is more than 10 minutes from each: it would open another; retry once one has closed (10 minutes after its last frame)",
            limits.open_passes,
            format_utc(time)
        ),
        wait.clamp(1, 2 * 86_400) as u64,
    ).into())
}

/// The satellite's pass that `time` belongs to: the open one whose frames reach within
/// [`PASS_GAP`] of it, or a new one (within the sender's cap on open passes).
async fn open_pass(
    tx: &mut Tx<'_>,
    sat: i64,
    who: Sender,
    time: &DateTime<Utc>,
    now: DateTime<Utc>,
    limits: &LiveLimits,
) -> AppResult<i64> {
    let user = who.user;
    let at = format_utc(time);
    // Which pass: by reception time alone, the frames within PASS_GAP of this one.
    let (from, to) = (
        format_utc(&(*time - PASS_GAP)),
        format_utc(&(*time + PASS_GAP)),
    );
    let span = chrono::Duration::milliseconds((limits.max_span_s * 1e3) as i64);
    let (earliest, latest) = (format_utc(&(*time - span)), format_utc(&(*time + span)));
    let open = db::live::open_pass_near(tx, sat, (&from, &to), (&earliest, &latest)).await?;
    if let Some((id, created_at)) = open {
        // When it closes: by the later clock, so that frames posted late keep it open while
        // they come; but arrivals extend it only within `max_span_s` of its opening, or frames
        // re-dated into its span (no time window) would hold it open, and its run back, forever.
        let opened = parse_utc(&created_at).unwrap_or(now);
        let until = (*time + PASS_GAP).max(now.min(opened + span) + PASS_GAP);
        db::live::extend_pass(tx, id, &at, &format_utc(&until)).await?;
        return Ok(id);
    }
    let until = format_utc(&((*time).max(now) + PASS_GAP));
    check_open_passes(tx, sat, who, time, now, limits).await?;
    let id = db::live::insert_pass(tx, sat, &at, user, &until).await?;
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
/// The samples are checked as an upload's are ([`crate::ingest::check_limits`] with
/// `max_span_s`): a pass that fails them closes without samples and without a run, the reason
/// in the audit. A pass a station opened queues its run under that station's own quota of
/// `max_queued` (`requested_by` none), never its issuer's; one an operator opened, under the
/// operator's. Returns the passes closed.
pub async fn close_due(
    pool: &Pool,
    now: DateTime<Utc>,
    max_queued: i64,
    max_span_s: f64,
) -> AppResult<Vec<i64>> {
    let due = db::live::due(pool, &format_utc(&now)).await?;
    let mut closed = Vec::new();
    for (pass, user) in due {
        let raws = db::live::frames_first_heard(pool, pass).await?;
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
        let mut parsed = crate::ingest::Parsed {
            format: "ax25-hex",
            media_type: "application/octet-stream",
            telemetry,
            frames: Vec::new(),
            clock,
        };
        let refused = crate::ingest::check_limits(&parsed, max_span_s).err();
        if refused.is_some() {
            parsed.telemetry.samples.clear();
        }
        let (telemetry, clock) = (parsed.telemetry, parsed.clock);
        let opener = db::live::opener_station(pool, pass).await?;
        let mut tx = db::begin_write(pool).await?;
        // Another instance may have closed it since the list was read: the write lock makes
        // this check and the close one step.
        if !db::live::still_due(&mut tx, pass, &format_utc(&now)).await? {
            continue;
        }
        db::passes::insert_samples(&mut tx, pass, &telemetry.samples).await?;
        let (first, last) = (telemetry.samples.first(), telemetry.samples.last());
        let span = (
            first.map(|s| format_utc(&s.time)),
            last.map(|s| format_utc(&s.time)),
        );
        let n = telemetry.samples.len() as i64;
        db::live::close(&mut tx, pass, n, telemetry.has_gyro, span).await?;
        db::passes::set_clock(&mut tx, pass, clock.as_ref()).await?;
        let mut detail = format!("{} frames, {} samples", raws.len(), telemetry.samples.len());
        if let Some(c) = &clock {
            detail += &format!(
                ", on-board clock offset {:.1} s ± {:.1} s over {} frames",
                c.offset_s, c.spread_s, c.frames
            );
        }
        let steady = crate::domain::clock::check_run(pass, clock.as_ref());
        let no_run = match (&refused, steady) {
            (Some(e), _) => Some(format!("no samples and no run: {}", e.detail)),
            (None, Err(e)) => Some(format!("no run: {}", e.0.detail)),
            (None, Ok(_)) if telemetry.samples.is_empty() => None,
            (None, Ok(_)) => queue_run(&mut tx, pass, opener, user, max_queued)
                .await?
                .map(|why| format!("no run: {why}")),
        };
        if let Some(why) = &no_run {
            tracing::warn!("live pass {pass} closed: {why}");
            detail += &format!("; {why}");
        }
        audit(
            &mut tx,
            None,
            "pass.closed",
            &format!("pass/{pass}"),
            Some(&detail),
        )
        .await?;
        tx.commit().await?;
        closed.push(pass);
    }
    Ok(closed)
}

/// Queues the run of a closed live pass: under the quota of the station that opened it
/// (`requested_by` none, so that its issuer's own quota is untouched), or of the operator who
/// did. Why there is none, when the quota is full (the pass keeps its samples: an operator may
/// queue its run later).
async fn queue_run(
    tx: &mut Tx<'_>,
    pass: i64,
    station: Option<i64>,
    user: Option<i64>,
    max_queued: i64,
) -> AppResult<Option<String>> {
    if let Some(station) = station {
        let pending = db::runs::pending_of_station(tx, station).await?;
        if pending >= max_queued {
            return Ok(Some(format!(
                "station {station} has {pending} runs queued or running, at most {max_queued} (MAGOPS_MAX_QUEUED_RUNS)"
            )));
        }
    }
    let requested_by = if station.is_some() { None } else { user };
    let queued = crate::app::runs::create_run_in(
        tx,
        pass,
        None,
        estimator::pipeline::Options::default(),
        requested_by,
        max_queued,
    )
    .await;
    Ok(queued.err().map(|e| AppError::from(e).public_detail()))
}

#[cfg(test)]
mod tests {
    use super::{names_station, reception_time};
    use estimator::time::format_utc;

    #[test]
    fn reception_times_with_a_zone_without_one_and_without_seconds() {
        for (text, utc) in [
            ("2018-08-22T13:48:22.417Z", "2018-08-22T13:48:22.417Z"),
            ("2018-08-22T16:48:22.417+03:00", "2018-08-22T13:48:22.417Z"),
            ("2018-08-22T13:48:22.417", "2018-08-22T13:48:22.417Z"),
            (" 2018-08-22 13:48:22 ", "2018-08-22T13:48:22.000Z"),
            ("2018-08-22T13:48Z", "2018-08-22T13:48:00.000Z"),
        ] {
            assert_eq!(format_utc(&reception_time(text).unwrap()), utc, "{text}");
        }
        for bad in ["yesterday", "2018-08-22", "2018-13-22T13:48:22", ""] {
            let error = reception_time(bad).expect_err(bad);
            assert_eq!(
                error,
                format!("`timestamp` `{bad}` is not a time: RFC 3339, or `YYYY-MM-DDTHH:MM:SS[.fff]` in UTC")
            );
        }
    }

    #[test]
    fn a_source_names_its_station_by_callsign_any_ssid_or_name() {
        let samara = |s: &str| names_station(s, Some("R2TST"), "Samara SSAU");
        for yes in [
            "R2TST",
            "r2tst",
            "R2TST-1",
            "R2TST-15",
            " samara ssau ",
            "SAMARA SSAU",
        ] {
            assert!(samara(yes), "{yes}");
        }
        for no in ["R2TS", "R2TSTX", "R2TST-16", "UA3ABC-1", "Samara", ""] {
            assert!(!samara(no), "{no}");
        }
        assert!(names_station("R2TST-1", Some("R2TST-2"), "x"));
        assert!(!names_station("R2TST", None, "Samara SSAU"));
        assert!(names_station("Samara SSAU", None, "Samara SSAU"));
    }
}
