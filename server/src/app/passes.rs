//! Passes: a parsed upload stored whole in the caller's transaction, with its raw body kept
//! verbatim, and read back as telemetry.
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::Tx;
use crate::domain::RuleError;
use crate::ingest::Parsed;
use estimator::telemetry::Telemetry;
use sha2::Digest;
use sha2::Sha256;

/// Stores a parsed upload as a pass, all in the caller's transaction. Returns the pass id.
pub async fn store_pass(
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
