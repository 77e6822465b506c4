//! Queueing a run: the pass must have samples, the TLE must be the satellite's; cancelling
//! one, and storing a worker's outcome.
use crate::app::AppResult;
use crate::db::{self, audit, Pool, Tx};
use crate::db::{DbError, DbResult};
use crate::domain::runs::{RunParams, RunStatus};
use crate::domain::RuleError;
use estimator::pipeline::{Options, Satellite, ESTIMATOR_VERSION};

/// Why a run was not queued.
#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    #[error("pass {0} does not exist")]
    NoPass(i64),
    #[error("pass {0} has no magnetometer samples to reconstruct")]
    NoSamples(i64),
    #[error("TLE {tle} does not belong to satellite {satellite}")]
    ForeignTle { tle: i64, satellite: i64 },
    #[error("satellite {0} has no TLE: upload one to POST /api/v1/satellites/{0}/tles")]
    NoTle(i64),
    #[error("you have {pending} runs queued or running; at most {max} (MAGOPS_MAX_QUEUED_RUNS): wait for them or cancel some")]
    Full { pending: i64, max: i64 },
    /// The run's options break a rule (`options.attitude_starts`).
    #[error("{0}")]
    Options(String),
    /// The pass's stored satellite parameters no longer decode.
    #[error("the pass's satellite parameters: {0}")]
    Corrupt(String),
    #[error(transparent)]
    Db(#[from] DbError),
}

impl QueueError {
    /// Whether the pass may still be stored, its run queued later (no TLE yet, the user's
    /// queue full, no samples).
    pub fn is_for_later(&self) -> bool {
        matches!(
            self,
            Self::NoSamples(_) | Self::NoTle(_) | Self::Full { .. }
        )
    }
}

/// Queues a run for a pass in its own write transaction (`POST /passes/{id}/runs`): 422 naming
/// `clock` when the pass's on-board clock did not hold still, else [`create_run_in`].
pub async fn create_run(
    pool: &Pool,
    pass_id: i64,
    tle_id: Option<i64>,
    options: Options,
    user_id: Option<i64>,
    max_pending: i64,
) -> AppResult<i64> {
    let mut tx = db::begin_write(pool).await?;
    // A pass whose on-board clock did not hold still has mis-timed samples: 422 naming it.
    let clock = db::passes::clock(&mut tx, pass_id).await?;
    crate::domain::clock::check_run(pass_id, clock.as_ref())?;
    let run_id = create_run_in(&mut tx, pass_id, tle_id, options, user_id, max_pending).await?;
    tx.commit().await?;
    Ok(run_id)
}

/// Queues a run for a pass in the caller's transaction. The TLE is the one named, or the
/// satellite's TLE whose epoch is nearest the pass start. [`QueueError::Full`] when the user
/// has `max_pending` runs queued or running.
pub(super) async fn create_run_in(
    tx: &mut Tx<'_>,
    pass_id: i64,
    tle_id: Option<i64>,
    options: Options,
    user_id: Option<i64>,
    max_pending: i64,
) -> Result<i64, QueueError> {
    let pass = db::runs::pass_for_run(tx, pass_id)
        .await?
        .ok_or(QueueError::NoPass(pass_id))?;
    let sat = pass.satellite_id;
    if pass.samples == 0 {
        return Err(QueueError::NoSamples(pass_id));
    }
    let tle_id = match tle_id {
        Some(id) => db::tles::of_satellite(tx, id, sat)
            .await?
            .ok_or(QueueError::ForeignTle {
                tle: id,
                satellite: sat,
            })?,
        None => db::tles::nearest(tx, sat, pass.start_utc.as_deref())
            .await?
            .ok_or(QueueError::NoTle(sat))?,
    };
    if let Some(user) = user_id {
        let pending = db::runs::pending_of(tx, user).await?;
        if pending >= max_pending {
            return Err(QueueError::Full {
                pending,
                max: max_pending,
            });
        }
    }
    options
        .validate()
        .map_err(|e| QueueError::Options(e.to_string()))?;
    let satellite: Satellite =
        serde_json::from_str(&pass.params).map_err(|e| QueueError::Corrupt(e.to_string()))?;
    let params = serde_json::to_string(&RunParams { satellite, options })
        .map_err(|e| QueueError::Corrupt(e.to_string()))?;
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

/// Cancels a queued or running run for `user` (`name` says by whom), audited `run.cancel`:
/// 404 without it, 409 for a finished one.
pub async fn cancel(pool: &Pool, user: i64, name: &str, id: i64) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let reason = format!("cancelled by {name}");
    let status = db::runs::cancel(&mut tx, id, user, &reason)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("run {id}")))?;
    if !matches!(status, RunStatus::Queued | RunStatus::Running) {
        return Err(RuleError::conflict(format!(
            "run {id} is {status}: only a queued or running run can be cancelled"
        ))
        .into());
    }
    audit(
        &mut tx,
        Some(user),
        "run.cancel",
        &format!("run/{id}"),
        Some(status.as_str()),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Stores a run's outcome and its audit entry in one write transaction, if `owner` still
/// holds the run's lease (else nothing: the run belongs to another instance now); a failure
/// also queues the `run.failed` webhook event.
pub async fn finish(
    pool: &Pool,
    id: i64,
    owner: &str,
    outcome: &Result<serde_json::Value, String>,
) -> DbResult<()> {
    let mut tx = db::begin_write(pool).await?;
    match outcome {
        Ok(result) => {
            // The summary is the document without its series (what `GET /runs/{id}` serves).
            let summary = match result {
                serde_json::Value::Object(m) => serde_json::Value::Object(
                    m.iter()
                        .filter(|(k, _)| k.as_str() != "series")
                        .map(|(k, v)| (k.clone(), v.clone()))
                        .collect(),
                )
                .to_string(),
                other => other.to_string(),
            };
            if !db::runs::succeed(&mut tx, id, owner, &result.to_string(), &summary).await? {
                tracing::warn!("run {id}: the lease was lost before the result was stored");
                return Ok(());
            }
            audit(&mut tx, None, "run.succeeded", &format!("run/{}", id), None).await?;
        }
        Err(e) => {
            if !db::runs::fail(&mut tx, id, owner, e).await? {
                tracing::warn!("run {id}: the lease was lost before the failure was stored");
                return Ok(());
            }
            audit(&mut tx, None, "run.failed", &format!("run/{}", id), Some(e)).await?;
            let event = serde_json::json!({"run_id": id, "error": e});
            db::webhooks::enqueue(&mut tx, "run.failed", &format!("run/{id}"), None, &event)
                .await?;
        }
    }
    Ok(tx.commit().await?)
}
