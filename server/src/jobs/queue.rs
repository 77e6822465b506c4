//! Queueing a run: the pass must have samples, the TLE must be the satellite's.
use crate::db::{self, audit, Tx};
use crate::domain::runs::RunParams;
use crate::error::{ApiError, ApiResult};
use estimator::pipeline::{Options, Satellite, ESTIMATOR_VERSION};

/// Queues a run for a pass. The TLE is the one named, or the satellite's TLE whose epoch is
/// nearest the pass start. 429 when the user has `max_pending` runs queued or running.
pub async fn create_run(
    tx: &mut Tx<'_>,
    pass_id: i64,
    tle_id: Option<i64>,
    options: Options,
    user_id: Option<i64>,
    max_pending: i64,
) -> ApiResult<i64> {
    let pass = db::runs::pass_for_run(tx, pass_id)
        .await?
        .ok_or_else(|| ApiError::not_found(&format!("pass {pass_id}")))?;
    let sat = pass.satellite_id;
    if pass.samples == 0 {
        return Err(ApiError::conflict(format!(
            "pass {pass_id} has no magnetometer samples to reconstruct"
        )));
    }
    let tle_id = match tle_id {
        Some(id) => db::tles::of_satellite(tx, id, sat).await?.ok_or_else(|| {
            ApiError::unprocessable(format!("TLE {id} does not belong to satellite {sat}"))
                .field("tle_id")
        })?,
        None => db::tles::nearest(tx, sat, pass.start_utc.as_deref())
            .await?
            .ok_or_else(|| {
                ApiError::conflict(format!(
                    "satellite {sat} has no TLE: upload one to POST /api/v1/satellites/{sat}/tles"
                ))
            })?,
    };
    if let Some(user) = user_id {
        let pending = db::runs::pending_of(tx, user).await?;
        if pending >= max_pending {
            return Err(ApiError::too_many(
                format!("you have {pending} runs queued or running; at most {max_pending} (MAGOPS_MAX_QUEUED_RUNS): wait for them or cancel some"),
                30,
            ));
        }
    }
    options
        .validate()
        .map_err(|e| ApiError::unprocessable(e.to_string()).field("options.attitude_starts"))?;
    let satellite: Satellite = serde_json::from_str(&pass.params).map_err(ApiError::internal)?;
    let params =
        serde_json::to_string(&RunParams { satellite, options }).map_err(ApiError::internal)?;
    let id = db::runs::insert(tx, pass_id, tle_id, &params, ESTIMATOR_VERSION, user_id).await?;
    audit(
        tx,
        user_id,
        "run.queue",
        &format!("run/{id}"),
        Some(&format!("pass {pass_id}, TLE {tle_id}")),
    )
    .await?;
    Ok(id)
}
