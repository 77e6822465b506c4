//! Passes: a parsed upload stored whole in one write transaction (its raw body kept verbatim,
//! its frames checked against the alarm limits, its first run queued), and read back as
//! telemetry.
use crate::app::runs::create_run_in;
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::{Pool, Tx};
use crate::domain::clock::ClockOffset;
use crate::domain::satellites::SatelliteIn;
use crate::domain::stations::StationIn;
use crate::domain::RuleError;
use crate::ingest::Parsed;
use estimator::pipeline::Options;
use estimator::telemetry::Telemetry;
use sha2::Digest;
use sha2::Sha256;

/// What an upload stored: the pass, its first run (if one was queued) and what to look at.
#[derive(Debug)]
pub struct Uploaded {
    pub pass_id: i64,
    pub run_id: Option<i64>,
    pub warnings: Vec<String>,
}

/// An upload as received: the satellite, the receiving station, who sent it, its bytes as
/// parsed, and `?duplicate=`.
pub struct Upload<'a> {
    pub satellite_id: i64,
    pub station_id: Option<i64>,
    pub user_id: i64,
    pub body: &'a [u8],
    pub parsed: &'a Parsed,
    pub duplicate: Option<&'a str>,
}

/// Stores an upload whole in one write transaction, or nothing: the duplicate check (409
/// naming the pass unless `duplicate` is `allow`), the pass with its body, samples and frames
/// (checked against the alarm limits), and its first run under the user's quota of
/// `max_pending` (none, with a warning, when it has no samples, its clock did not hold still,
/// the satellite has no TLE or the queue is full).
pub async fn upload(pool: &Pool, up: Upload<'_>, max_pending: i64) -> AppResult<Uploaded> {
    let (satellite_id, user_id, body, parsed) = (up.satellite_id, up.user_id, up.body, up.parsed);
    let mut tx = db::begin_write(pool).await?;
    refuse_duplicate(&mut tx, satellite_id, body, up.duplicate).await?;
    let pass_id = store_pass(&mut tx, satellite_id, up.station_id, user_id, body, parsed).await?;
    let mut warnings = Vec::new();
    let run_id = first_run(
        &mut tx,
        pass_id,
        parsed,
        user_id,
        max_pending,
        &mut warnings,
    )
    .await?;
    tx.commit().await?;
    Ok(Uploaded {
        pass_id,
        run_id,
        warnings,
    })
}

/// 409 naming the pass when the satellite already has an upload of these bytes, unless
/// `?duplicate=allow` (in the upload's transaction, so that two equal uploads cannot race).
async fn refuse_duplicate(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    body: &[u8],
    duplicate: Option<&str>,
) -> AppResult<()> {
    match duplicate {
        Some("allow") => return Ok(()),
        Some(other) => {
            return Err(RuleError::invalid(format!(
                "`duplicate` may only be `allow`, not `{other}`"
            ))
            .field("duplicate")
            .into())
        }
        None => {}
    }
    let sha = hex::encode(Sha256::digest(body));
    match db::passes::by_upload_sha256(tx, satellite_id, &sha).await? {
        Some(existing) => Err(RuleError::conflict(format!(
            "these bytes (SHA-256 {sha}) are already stored for satellite {satellite_id} as pass {existing} (/api/v1/passes/{existing}); add ?duplicate=allow to store them again"
        ))
        .existing_id(existing)
        .into()),
        None => Ok(()),
    }
}

/// Queues the first run of a new pass, or says why there is none.
async fn first_run(
    tx: &mut Tx<'_>,
    pass_id: i64,
    parsed: &Parsed,
    user: i64,
    max_pending: i64,
    warnings: &mut Vec<String>,
) -> AppResult<Option<i64>> {
    if parsed.telemetry.samples.is_empty() {
        warnings.push("no magnetometer samples: nothing to reconstruct".to_string());
        return Ok(None);
    }
    // A clock that did not hold still mis-times the samples: stored, not reconstructed.
    if let Some(w) = parsed.clock.as_ref().and_then(ClockOffset::warning) {
        warnings.push(w);
        return Ok(None);
    }
    match create_run_in(
        tx,
        pass_id,
        None,
        Options::default(),
        Some(user),
        max_pending,
    )
    .await
    {
        Ok(r) => Ok(Some(r)),
        // The pass is stored either way: without a TLE, or with the user's queue full, it
        // waits for a run queued later.
        Err(e) if e.is_for_later() => {
            warnings.push(e.to_string());
            Ok(None)
        }
        Err(e) => Err(e.into()),
    }
}

/// The demo seed's satellite (with its TLE, as `admin`), its station (not audited, as seeded
/// before) and its simulated pass `body` with its run, all in one write transaction.
pub async fn seed_demo(
    pool: &Pool,
    admin: i64,
    satellite: SatelliteIn,
    tle: &str,
    station: &StationIn,
    body: &[u8],
    parsed: &Parsed,
) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let sat_id = crate::app::satellites::store_satellite(&mut tx, admin, satellite, &[tle]).await?;
    // As seeded before: the demo station is not in the audit log.
    let station = db::stations::insert(&mut tx, station).await?;
    let pass = store_pass(&mut tx, sat_id, Some(station), admin, body, parsed).await?;
    create_run_in(
        &mut tx,
        pass,
        None,
        Options::default(),
        Some(admin),
        i64::MAX,
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Stores a parsed upload as a pass, all in the caller's transaction. Returns the pass id.
async fn store_pass(
    tx: &mut Tx<'_>,
    satellite_id: i64,
    station_id: Option<i64>,
    user_id: i64,
    body: &[u8],
    parsed: &Parsed,
) -> AppResult<i64> {
    let t = &parsed.telemetry;
    let pass = db::passes::NewPass {
        satellite_id,
        station_id,
        user_id,
        format: parsed.format,
        telemetry: t,
        clock: parsed.clock.as_ref(),
    };
    let pass_id = db::passes::insert(tx, &pass).await?;
    let sha = hex::encode(Sha256::digest(body));
    db::passes::insert_upload(tx, pass_id, parsed.media_type, &sha, body).await?;
    db::passes::insert_samples(tx, pass_id, &t.samples).await?;
    let mut checked = Vec::new();
    for f in &parsed.frames {
        let row = db::passes::FrameRow {
            idx: f.index as i64,
            received_utc: f.received_utc.clone(),
            kind: f.kind.clone(),
            error: f.error.clone(),
            decoded: f.decoded.as_ref().map(|d| d.to_string()),
            raw: f.raw.clone(),
            time_utc: frame_time(f, parsed.clock.as_ref()),
        };
        db::passes::insert_frame(tx, pass_id, &row).await?;
        checked.push(row);
    }
    let frames: Vec<_> = parsed
        .frames
        .iter()
        .zip(&checked)
        .filter_map(|(f, row)| {
            Some(crate::app::alarms::Checked {
                frame: row.idx,
                time_utc: row.time_utc.as_deref(),
                decoded: f.decoded.as_ref()?,
            })
        })
        .collect();
    crate::app::alarms::check_frames(tx, satellite_id, pass_id, &frames).await?;
    let mut detail = format!(
        "{} samples, {} frames, {}",
        t.samples.len(),
        parsed.frames.len(),
        parsed.format
    );
    if let Some(c) = &parsed.clock {
        detail += &format!(
            ", on-board clock offset {:.1} s ± {:.1} s over {} frames",
            c.offset_s, c.spread_s, c.frames
        );
    }
    audit(
        tx,
        Some(user_id),
        "pass.upload",
        &format!("pass/{pass_id}"),
        Some(&detail),
    )
    .await?;
    Ok(pass_id)
}

/// A frame's time on the housekeeping axis: its reception time, else its on-board time
/// corrected by the pass's clock offset (as the samples are), else none.
fn frame_time(
    f: &crate::ingest::FrameReport,
    clock: Option<&crate::domain::clock::ClockOffset>,
) -> Option<String> {
    if let Some(rx) = &f.received_utc {
        return Some(rx.clone());
    }
    let onboard = estimator::time::parse_utc(f.onboard_utc.as_deref()?).ok()?;
    let shift = clock.map_or(0, |c| (c.offset_s * 1e3).round() as i64);
    Some(estimator::time::format_utc(
        &(onboard + chrono::Duration::milliseconds(shift)),
    ))
}

/// The stored samples of a pass, as telemetry (404 if there is no such pass).
pub async fn load_telemetry(pool: &crate::db::Pool, pass_id: i64) -> AppResult<Telemetry> {
    Ok(db::passes::telemetry(pool, pass_id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("pass {pass_id}")))?)
}
