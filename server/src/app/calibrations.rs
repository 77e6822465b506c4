//! Multi-pass calibrations: queued over a span of a satellite's passes, their outcome stored by
//! the worker that claimed them; each in one write transaction, audited in it.
use crate::app::AppResult;
use crate::db::{self, audit, DbResult, Pool};
use crate::domain::RuleError;

/// Queues a calibration of satellite `satellite_id` over its passes starting in `[from, to)`
/// for `user`, audited `calibration.queue`: 422 naming `from` when no pass with samples starts
/// in it. Its id.
pub async fn queue(
    pool: &Pool,
    user: i64,
    satellite_id: i64,
    from: &str,
    to: &str,
) -> AppResult<i64> {
    let id = satellite_id;
    let mut tx = db::begin_write(pool).await?;
    let passes = db::calibrations::passes_in_span(&mut tx, id, from, to).await?;
    if passes == 0 {
        return Err(RuleError::invalid(format!(
            "satellite {id} has no pass with samples starting in [{from}, {to}): widen `from`/`to`"
        ))
        .field("from")
        .into());
    }
    let cal = db::calibrations::insert(
        &mut tx,
        id,
        from,
        to,
        estimator::pipeline::ESTIMATOR_VERSION,
        Some(user),
    )
    .await?;
    audit(
        &mut tx,
        Some(user),
        "calibration.queue",
        &format!("calibration/{cal}"),
        Some(&format!("satellite {id}, [{from}, {to}), {passes} passes")),
    )
    .await?;
    tx.commit().await?;
    Ok(cal)
}

/// Stores a calibration's outcome and its audit entry in one write transaction, if `owner`
/// still holds its lease (else nothing).
pub async fn finish(
    pool: &Pool,
    id: i64,
    owner: &str,
    outcome: &Result<serde_json::Value, String>,
) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let object = format!("calibration/{id}");
    match outcome {
        Ok(result) => {
            if !db::calibrations::succeed(&mut tx, id, owner, &result.to_string()).await? {
                return Ok(());
            }
            let detail = format!(
                "{} passes used, {} set aside",
                result["passes_used"].as_array().map_or(0, Vec::len),
                result["passes_set_aside"].as_array().map_or(0, Vec::len)
            );
            audit(
                &mut tx,
                None,
                "calibration.succeeded",
                &object,
                Some(&detail),
            )
            .await?;
        }
        Err(e) => {
            if !db::calibrations::fail(&mut tx, id, owner, e).await? {
                return Ok(());
            }
            audit(&mut tx, None, "calibration.failed", &object, Some(e)).await?;
        }
    }
    Ok(tx.commit().await?)
}
