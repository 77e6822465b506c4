//! Multi-pass calibrations worked by the same workers as the runs (a worker that finds no run
//! queued looks here): claimed with a lease the worker renews, computed on a blocking thread,
//! stored with an audit entry. Each pass of the span is loaded as a run loads its pass (its
//! samples, and the satellite's TLE nearest its start), turned into calibration pairs, and all
//! are pooled by `estimator::calibration::calibrate_passes` (docs/calibrations.md).
use super::WorkerSetup;
use crate::db::{self, DbResult, Pool};
use crate::domain::calibrations::{self as domain, BatchRun, NoOrbit, PassMeta};
use estimator::calibration::{calibrate_passes, PassPairs};
use estimator::reconstruction::Pass;
use estimator::telemetry::Telemetry;
use std::time::Duration;

/// Succeeded runs looked through for the latest full one (calibration-only runs have no batch).
const RUNS_LOOKED_AT: i64 = 200;

fn lease_until(lease: Duration) -> String {
    let lease = chrono::Duration::from_std(lease).unwrap_or(chrono::Duration::seconds(30));
    estimator::time::format_utc(&(chrono::Utc::now() + lease))
}

/// Everything the computation needs, loaded before it starts.
struct Inputs {
    satellite_id: i64,
    from: String,
    to: String,
    mag_noise_nt: f64,
    passes: Vec<LoadedPass>,
    latest_run: Option<BatchRun>,
}

/// A pass of the span: its meta, samples, and its telemetry with its TLE (or why there is none).
struct LoadedPass {
    meta: PassMeta,
    samples: i64,
    loaded: Result<(Telemetry, estimator::orbit::Tle), String>,
}

async fn load(pool: &Pool, c: &db::calibrations::ClaimedRow) -> Result<Inputs, String> {
    let e = |e: db::DbError| e.to_string();
    let sat = db::satellites::by_id(pool, c.satellite_id)
        .await
        .map_err(e)?
        .ok_or_else(|| format!("satellite {} does not exist", c.satellite_id))?;
    let params: estimator::pipeline::Satellite =
        serde_json::from_str(&sat.params).map_err(|e| e.to_string())?;
    let tles = db::calibrations::tles(pool, c.satellite_id)
        .await
        .map_err(e)?;
    let rows = db::calibrations::span_passes(pool, c.satellite_id, &c.from_utc, &c.to_utc)
        .await
        .map_err(e)?;
    let mut passes = Vec::with_capacity(rows.len());
    for row in rows {
        let meta = PassMeta {
            pass_id: row.id,
            station_id: row.station_id,
            start_utc: row.start_utc.clone(),
            reading_times: Vec::new(),
        };
        let telemetry = db::passes::telemetry(pool, row.id)
            .await
            .map_err(e)?
            .ok_or_else(|| format!("pass {} does not exist", row.id));
        // The TLE whose epoch is nearest the pass start, as a run takes by default.
        let start = row
            .start_utc
            .as_deref()
            .and_then(|t| estimator::time::parse_utc(t).ok());
        let tle = tles
            .iter()
            .min_by_key(
                |t| match (start, estimator::time::parse_utc(&t.epoch_utc)) {
                    (Some(s), Ok(e)) => (e - s).num_milliseconds().unsigned_abs(),
                    _ => u64::MAX,
                },
            )
            .ok_or_else(|| format!("satellite {} has no TLE", c.satellite_id))
            .and_then(|t| t.parse().map_err(|e| e.to_string()));
        passes.push(LoadedPass {
            meta,
            samples: row.samples,
            loaded: telemetry.and_then(|t| Ok((t, tle?))),
        });
    }
    let mut latest_run = None;
    for r in db::calibrations::latest_runs(pool, c.satellite_id, RUNS_LOOKED_AT)
        .await
        .map_err(e)?
    {
        let summary: Option<serde_json::Value> = r
            .summary
            .as_deref()
            .and_then(|s| serde_json::from_str(s).ok());
        if let Some((b, s)) = summary.as_ref().and_then(domain::batch_bias) {
            latest_run = Some(BatchRun {
                run_id: r.id,
                pass_id: r.pass_id,
                pass_start_utc: r.start_utc,
                mag_bias_nt: b,
                mag_bias_sigma_nt: s,
            });
            break;
        }
    }
    Ok(Inputs {
        satellite_id: c.satellite_id,
        from: c.from_utc.clone(),
        to: c.to_utc.clone(),
        mag_noise_nt: params.mag_noise_nt,
        passes,
        latest_run,
    })
}

/// The calibration itself (CPU work, on a blocking thread).
fn compute(inputs: Inputs) -> Result<serde_json::Value, String> {
    let mut pairs = Vec::new();
    let mut metas = Vec::new();
    let mut no_orbit = Vec::new();
    for LoadedPass {
        mut meta,
        samples,
        loaded,
    } in inputs.passes
    {
        let built = loaded.and_then(|(telemetry, tle)| {
            let pass = Pass::new(&telemetry, &tle).map_err(|e| e.to_string())?;
            Ok((telemetry, pass))
        });
        match built {
            Ok((telemetry, pass)) => {
                let (meas_nt, reference_nt) = pass.calibration_pairs();
                let (index, _) = pass.calibration_samples();
                meta.reading_times = index
                    .iter()
                    .map(|k| estimator::time::format_utc(&telemetry.samples[*k].time))
                    .collect();
                pairs.push(PassPairs {
                    id: meta.pass_id,
                    meas_nt,
                    reference_nt,
                });
                metas.push(meta);
            }
            Err(detail) => no_orbit.push(NoOrbit {
                meta,
                samples,
                detail,
            }),
        }
    }
    if pairs.is_empty() {
        return Err(format!(
            "no pass of the span could be paired with the field model: {}",
            no_orbit
                .iter()
                .map(|n| format!("pass {}: {}", n.meta.pass_id, n.detail))
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    let m = calibrate_passes(&pairs).map_err(|e| e.to_string())?;
    let bias = [m.bias_nt.x, m.bias_nt.y, m.bias_nt.z];
    let sigma = [m.bias_sigma_nt.x, m.bias_sigma_nt.y, m.bias_sigma_nt.z];
    let consistency = domain::consistency(&bias, &sigma, inputs.latest_run.as_ref());
    Ok(domain::document(
        inputs.satellite_id,
        &inputs.from,
        &inputs.to,
        &m,
        &metas,
        &no_orbit,
        inputs.mag_noise_nt,
        consistency,
    ))
}

enum Outcome {
    Done(Result<serde_json::Value, String>),
    Requeue,
    Lost,
}

/// Resolves when the shutdown begins (never without one).
async fn shutdown(limits: &mut WorkerSetup) {
    match &mut limits.shutdown {
        Some(rx) => {
            if *rx.borrow() {
                return;
            }
            if rx.changed().await.is_err() {
                std::future::pending::<()>().await
            }
        }
        None => std::future::pending().await,
    }
}

async fn execute(
    pool: &Pool,
    c: &db::calibrations::ClaimedRow,
    limits: &mut WorkerSetup,
) -> Outcome {
    let inputs = match load(pool, c).await {
        Ok(i) => i,
        Err(e) => return Outcome::Done(Err(e)),
    };
    let mut job = tokio::task::spawn_blocking(move || compute(inputs));
    let deadline = tokio::time::Instant::now() + limits.run_timeout;
    let renew_every = limits.lease / 3;
    let mut tick = tokio::time::interval(renew_every.min(limits.run_timeout / 2));
    tick.tick().await;
    loop {
        tokio::select! {
            result = &mut job => {
                return Outcome::Done(match result {
                    Err(e) => Err(format!("the estimator crashed: {e}")),
                    Ok(r) => r,
                });
            }
            _ = tick.tick() => {
                if let Some(m) = &limits.metrics {
                    m.heartbeat();
                }
                match db::calibrations::renew_lease(pool, c.id, &limits.owner, &lease_until(limits.lease)).await {
                    Ok(true) => {}
                    Ok(false) => return Outcome::Lost,
                    Err(e) => tracing::warn!("worker: renewing the lease of calibration {}: {e}", c.id),
                }
                if tokio::time::Instant::now() >= deadline {
                    return Outcome::Done(Err(format!(
                        "stopped after the run time limit of {} s (MAGOPS_RUN_TIMEOUT_S)",
                        limits.run_timeout.as_secs_f64()
                    )));
                }
            }
            _ = shutdown(limits) => return Outcome::Requeue,
        }
    }
}

/// Claims and completes one queued calibration within `limits`; `false` when there was none.
pub async fn run_next_within(pool: &Pool, limits: &mut WorkerSetup) -> DbResult<bool> {
    let (requeued, given_up) = db::calibrations::expire_leases(pool).await?;
    if requeued + given_up > 0 {
        tracing::warn!("calibrations: {requeued} requeued, {given_up} given up after their instance stopped renewing the lease");
    }
    let Some(c) = db::calibrations::claim(pool, &limits.owner, &lease_until(limits.lease)).await?
    else {
        return Ok(false);
    };
    let outcome = match execute(pool, &c, limits).await {
        Outcome::Done(o) => o,
        Outcome::Requeue => {
            db::calibrations::requeue(pool, c.id, &limits.owner).await?;
            return Ok(true);
        }
        Outcome::Lost => {
            tracing::warn!(
                "calibration {}: the lease was lost to another instance; dropped",
                c.id
            );
            return Ok(true);
        }
    };
    let mut attempt = 0;
    loop {
        match crate::app::calibrations::finish(pool, c.id, &limits.owner, &outcome).await {
            Err(e) if e.is_busy() && attempt < 5 => {
                attempt += 1;
                tracing::warn!(
                    "worker: storing calibration {} waits for the database: {e}",
                    c.id
                );
            }
            other => return other.map(|()| true),
        }
    }
}

/// Claims and completes one queued calibration with the default limits.
pub async fn run_next(pool: &Pool) -> DbResult<bool> {
    run_next_within(pool, &mut WorkerSetup::standalone()).await
}
