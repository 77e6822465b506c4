//! Queueing a run: the pass must have samples, the TLE must be the satellite's.
use crate::db::DbError;
use crate::db::{self, audit, Tx};
use crate::domain::runs::RunParams;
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

/// Queues a run for a pass. The TLE is the one named, or the satellite's TLE whose epoch is
/// nearest the pass start. [`QueueError::Full`] when the user has `max_pending` runs queued or running.
pub async fn create_run(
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
