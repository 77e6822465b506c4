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
    for f in &parsed.frames {
        let row = db::passes::FrameRow {
            idx: f.index as i64,
            received_utc: f.received_utc.clone(),
            kind: f.kind.clone(),
            error: f.error.clone(),
            decoded: f.decoded.as_ref().map(|d| d.to_string()),
            raw: f.raw.clone(),
        };
        db::passes::insert_frame(tx, pass_id, &row).await?;
    }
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

/// The stored samples of a pass, as telemetry (404 if there is no such pass).
pub async fn load_telemetry(pool: &crate::db::Pool, pass_id: i64) -> AppResult<Telemetry> {
    Ok(db::passes::telemetry(pool, pass_id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("pass {pass_id}")))?)
}
