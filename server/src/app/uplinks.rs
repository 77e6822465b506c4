//! Uplink packages: the gain design, a draft from a run (its gains, its bias and the
//! satellite's and station's callsigns), and the transitions of the two-person rule.
use crate::app::AppError;
use crate::app::AppResult;
use crate::db;
use crate::db::audit;
use crate::db::runs::DesignInputs;
use crate::db::Pool;
use crate::db::User;
use crate::domain::gains;
use crate::domain::runs::stored_report;
use crate::domain::satellites::Gains;
use crate::domain::uplinks;
use crate::domain::uplinks::Transition;
use crate::domain::RuleError;
use crate::radio::package::{Fields, Physical};
use crate::radio::Callsign;
use estimator::control::GainFigures;
use serde_json::Value;

/// The gain design from a run: the proposal and, where the satellite has gains on board (the
/// last package sent, or the ones entered with it), the same closed-loop figures for those, so
/// that a reviewer sees what changing them buys.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Design {
    #[serde(flatten)]
    pub proposal: GainFigures,
    /// The figures of the gains on board now, over the same starts and orbit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub onboard: Option<GainFigures>,
}

/// Seconds a caller refused for want of a design permit is asked to wait.
pub const DESIGN_RETRY_AFTER_S: u64 = 5;

/// Runs the gain design for a satellite from a run's residual bias σ (seconds of CPU, off the
/// async runtime), with one of `permits` (503 with `Retry-After` when none is free).
pub async fn design(
    pool: &Pool,
    permits: &std::sync::Arc<tokio::sync::Semaphore>,
    sat_id: i64,
    run_id: i64,
) -> AppResult<Design> {
    let r = run_of(pool, run_id, sat_id).await?;
    let result: Option<Value> = r
        .result
        .as_deref()
        .and_then(|x| serde_json::from_str(x).ok());
    design_of(permits, run_id, &r, result.as_ref()).await
}

/// Run `run_id` of satellite `sat_id` with what a design and a draft read of it, or 422 naming
/// `run_id`.
async fn run_of(pool: &Pool, run_id: i64, sat_id: i64) -> AppResult<DesignInputs> {
    Ok(db::runs::design_inputs(pool, run_id, sat_id)
        .await?
        .ok_or_else(|| {
            RuleError::invalid(format!("run {run_id} is not a run of satellite {sat_id}"))
                .field("run_id")
        })?)
}

/// [`design`] on a run already loaded, with its result document parsed.
async fn design_of(
    permits: &std::sync::Arc<tokio::sync::Semaphore>,
    run_id: i64,
    r: &DesignInputs,
    result: Option<&Value>,
) -> AppResult<Design> {
    let result = result
        .ok_or_else(|| RuleError::invalid(format!("run {run_id} has no result")).field("run_id"))?;
    let report = stored_report(run_id, result)?;
    let tle = db::tles::tle_of(
        r.tle_name.as_deref(),
        r.line1.as_deref(),
        r.line2.as_deref(),
        r.tle_omm.as_deref(),
    )?;
    let start = estimator::time::parse_utc(r.start_utc.as_deref().unwrap_or(""))
        .map_err(AppError::internal)?;
    let sat: estimator::pipeline::Satellite =
        serde_json::from_str(&r.params).map_err(AppError::internal)?;
    // The gains on board: `gains` of the satellite, which sending a package updates.
    // Typed: positive finite gains or none (a column written before gains were typed).
    let onboard = Gains::from_column(r.gains.as_deref()).map(|g| (g.k_omega, g.k_a));
    let mut spec = gains::spec(&sat);
    let largest = |v: [f64; 3]| v.iter().copied().fold(0.0, f64::max);
    spec.residual_bias_sigma_nt = largest(report.uplink.mag_bias_sigma_nt);
    // Without gyro data the design keeps its default residual gyro bias.
    if let Some(sig) = report.gyro_bias_sigma_dps {
        spec.residual_gyro_bias_sigma_dps = largest(sig);
    }
    // Seconds of CPU each: a few at once, the next caller told to come back. The permit goes
    // into the computation, which a client going away does not stop, so it is held until the
    // design is done, not until the request is dropped.
    let permit = permits.clone().try_acquire_owned().map_err(|_| {
        RuleError::unavailable(
            "the gain design is running for other requests (it takes seconds of CPU each); \
             retry shortly",
            DESIGN_RETRY_AFTER_S,
        )
    })?;
    tokio::task::spawn_blocking(move || -> estimator::Result<Design> {
        let _permit = permit;
        let (proposal, onboard) = gains::design_and_compare(tle, start, &spec, onboard)?;
        Ok(Design { proposal, onboard })
    })
    .await
    .map_err(AppError::internal)?
    .map_err(RuleError::from)
    .map_err(AppError::from)
}

/// A draft request.
#[derive(Debug, Clone)]
pub struct UplinkIn {
    pub run_id: i64,
    /// Gains to send; both absent: the gain design's proposal. At most the satellite's
    /// `limits.max_k_omega` / `max_k_a`.
    pub k_omega: Option<f64>,
    pub k_a: Option<f64>,
    /// Validity window from now [h] (default 24).
    pub valid_hours: Option<f64>,
    /// The station whose callsign sends it (default: the first with a callsign).
    pub station_id: Option<i64>,
    /// A succeeded multi-pass calibration of this satellite (docs/calibrations.md) whose pooled
    /// bias the package carries instead of the run's (`source = "multi_pass"`); the run still
    /// gives the gyro bias (or keeps the one on board) and the gain design's inputs.
    pub calibration_id: Option<i64>,
}

/// The satellite end of an uplink: NORAD id, callsign, limits.
struct Target {
    norad: u32,
    callsign: Callsign,
    limits: uplinks::Limits,
}

async fn target(pool: &Pool, sat_id: i64) -> AppResult<Target> {
    let sat = db::satellites::by_id(pool, sat_id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("satellite {sat_id}")))?;
    let norad = sat
        .norad_id
        .ok_or_else(|| RuleError::invalid("the satellite has no NORAD id").field("norad_id"))?;
    let call = sat.callsign.ok_or_else(|| {
        RuleError::invalid("the satellite has no callsign to address").field("callsign")
    })?;
    Ok(Target {
        // NORAD ids are five digits (TLE columns 3–7), checked against the TLEs.
        norad: u32::try_from(norad).map_err(AppError::internal)?,
        callsign: stored_callsign(&call, "callsign")?,
        limits: uplinks::stored_limits(sat.limits.as_deref())?,
    })
}

/// A stored callsign (validated when it was stored).
fn stored_callsign(call: &str, field: &str) -> AppResult<Callsign> {
    Callsign::parse(call)
        .map_err(|e| RuleError::invalid(e).field(field.to_string()))
        .map_err(AppError::from)
}

/// The callsign of the station named, or of the first station with one.
async fn station_call(pool: &Pool, station_id: Option<i64>) -> AppResult<Callsign> {
    let call = match station_id {
        Some(id) => {
            db::stations::by_id(pool, id)
                .await?
                .ok_or_else(|| {
                    RuleError::invalid(format!("station {id} does not exist")).field("station_id")
                })?
                .callsign
        }
        None => db::stations::first_with_callsign(pool)
            .await?
            .and_then(|s| s.callsign),
    };
    let call = call.ok_or_else(|| {
        RuleError::invalid("no ground station with a callsign to send from").field("station_id")
    })?;
    stored_callsign(&call, "station_id")
}

/// The gains to send: both given, or neither for the design's proposal (with its figures).
async fn gains_for(
    permits: &std::sync::Arc<tokio::sync::Semaphore>,
    run: &DesignInputs,
    result: Option<&Value>,
    input: &UplinkIn,
) -> AppResult<(f64, f64, Option<String>)> {
    match (input.k_omega, input.k_a) {
        (Some(kw), Some(ka)) => Ok((kw, ka, None)),
        (None, None) => {
            let d = design_of(permits, input.run_id, run, result).await?;
            let figures = serde_json::to_string(&d).map_err(AppError::internal)?;
            Ok((d.proposal.k_omega, d.proposal.k_a, Some(figures)))
        }
        _ => Err(
            RuleError::invalid("give both k_omega and k_a, or neither for the proposal")
                .field("k_a")
                .into(),
        ),
    }
}

/// The run's estimates with the magnetometer bias of multi-pass calibration `id` instead, where
/// it passes its own gate (`domain::calibrations::multi_pass_bias`), or 422 naming
/// `calibration_id`.
async fn with_multi_pass_bias(
    pool: &Pool,
    sat_id: i64,
    id: i64,
    est: uplinks::Estimates,
) -> AppResult<uplinks::Estimates> {
    let row = db::calibrations::by_id(pool, id)
        .await?
        .filter(|r| r.satellite_id == sat_id)
        .ok_or_else(|| {
            RuleError::invalid(format!(
                "calibration {id} is not a calibration of satellite {sat_id}"
            ))
            .field("calibration_id")
        })?;
    let result: Option<Value> = row
        .result
        .as_deref()
        .map(serde_json::from_str)
        .transpose()
        .map_err(AppError::internal)?;
    let mp = crate::domain::calibrations::multi_pass_bias(id, row.status, result.as_ref())?;
    Ok(uplinks::Estimates {
        bias_source: format!(
            "{} (calibration {id}: {} passes, {} samples, {} to {})",
            mp.source, mp.passes, mp.samples, mp.from_utc, mp.to_utc
        ),
        mag_bias_nt: mp.mag_bias_nt,
        mag_bias_sigma_nt: mp.mag_bias_sigma_nt,
        ..est
    })
}

/// Builds and stores a draft uplink package from a run that passes the gate; its id.
pub async fn draft_uplink(
    pool: &Pool,
    permits: &std::sync::Arc<tokio::sync::Semaphore>,
    user: i64,
    sat_id: i64,
    input: &UplinkIn,
) -> AppResult<i64> {
    let target = target(pool, sat_id).await?;
    // Loaded and parsed once (a result document is megabytes), for the gate and the design.
    let run = run_of(pool, input.run_id, sat_id).await?;
    let result: Option<Value> = run
        .result
        .as_deref()
        .map(serde_json::from_str)
        .transpose()
        .map_err(AppError::internal)?;
    let onboard = db::uplinks::onboard(pool, sat_id).await?;
    let onboard_gyro = uplinks::onboard_gyro_bias(onboard.first().map(|r| r.fields.as_str()));
    let valid_from = chrono::Utc::now().timestamp();
    let est = uplinks::gate(
        input.run_id,
        run.status,
        result.as_ref(),
        onboard_gyro,
        valid_from,
    )?;
    let est = match input.calibration_id {
        Some(id) => with_multi_pass_bias(pool, sat_id, id, est).await?,
        None => est,
    };
    est.check(&target.limits)?;
    let (k_omega, k_a, design) = gains_for(permits, &run, result.as_ref(), input).await?;
    uplinks::check_gains(k_omega, k_a, &target.limits)?;
    let hours = uplinks::valid_hours(input.valid_hours)?;
    let station = station_call(pool, input.station_id).await?;
    let now_s = chrono::Utc::now().timestamp() as u32;
    let until = now_s.saturating_add((hours * 3600.0) as u32);
    let mut tx = db::begin_write(pool).await?;
    // The write comes first so that concurrent requests queue on SQLite's write lock.
    let seq = db::satellites::next_uplink_seq(&mut tx, sat_id).await?;
    let fields = Fields::new(&Physical {
        norad_id: target.norad,
        sequence: u32::try_from(seq).map_err(AppError::internal)?,
        created_unix_s: now_s,
        valid_from_unix_s: now_s,
        valid_until_unix_s: until,
        k_omega,
        k_a,
        mag_bias_nt: est.mag_bias_nt,
        gyro_bias_dps: est.gyro_bias_dps,
    })
    .map_err(|e| RuleError::invalid(e.to_string()).field(e.field))?;
    let package = fields.encode();
    let (station, satellite) = (station.to_string(), target.callsign.to_string());
    let new = db::uplinks::NewUplink {
        satellite_id: sat_id,
        run_id: input.run_id,
        sequence: seq,
        fields: serde_json::to_string(&fields).map_err(AppError::internal)?,
        design,
        package: &package,
        station_call: &station,
        satellite_call: &satellite,
        created_by: user,
    };
    let id = db::uplinks::insert(&mut tx, &new).await?;
    let (b, s) = (est.mag_bias_nt, est.mag_bias_sigma_nt);
    let detail = format!(
        "satellite {sat_id}, sequence {seq}, run {}, magnetometer bias from {} ({:.0}, {:.0}, {:.0}) ± ({:.1}, {:.1}, {:.1}) nT, gyro bias from {}",
        input.run_id, est.bias_source, b[0], b[1], b[2], s[0], s[1], s[2], est.gyro_source
    ) + &est.drift_note.as_ref().map_or(String::new(), |n| format!("; {n}"));
    audit(
        &mut tx,
        Some(user),
        "uplink.create",
        &format!("uplink/{id}"),
        Some(&detail),
    )
    .await?;
    let event = serde_json::json!({"uplink_id": id, "satellite_id": sat_id, "sequence": seq, "run_id": input.run_id, "detail": detail});
    db::webhooks::enqueue(
        &mut tx,
        "uplink.awaiting_approval",
        &format!("uplink/{id}"),
        None,
        &event,
    )
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Moves an uplink from one state to the next under the rules, in one write transaction: an
/// approval under the two-person rule over both accounts' creation chains
/// (`uplinks::may_approve`), neither an approval nor a send past `valid_until`. The database
/// refuses the same (migration 0014).
pub async fn transition(pool: &Pool, user: &User, id: i64, t: Transition) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let row = db::uplinks::state(&mut tx, id)
        .await?
        .ok_or_else(|| RuleError::not_found(&format!("uplink {id}")))?;
    let fields = Fields::decode(&row.package).map_err(AppError::internal)?;
    let now_s = chrono::Utc::now().timestamp();
    if t == Transition::Approve {
        let author = db::users::holders(&mut *tx, row.created_by).await?;
        let approver = db::users::holders(&mut *tx, user.id).await?;
        uplinks::may_approve(id, user.role, row.state, &fields, now_s, &author, &approver)?;
    }
    let to = t.apply(id, row.state)?;
    t.check_validity(id, &fields, now_s)?;
    if !db::uplinks::set_state(&mut tx, id, t, row.state, user.id).await? {
        return Err(RuleError::conflict(format!("uplink {id} changed meanwhile")).into());
    }
    if t == Transition::Send {
        // Sent: its values are what is on board now.
        let values = uplinks::physical(&fields);
        db::uplinks::record_onboard(&mut tx, row.satellite_id, id, &values, user.id).await?;
    }
    let detail = format!("{} → {to}", row.state);
    let action = format!("uplink.{}", t.action());
    audit(
        &mut tx,
        Some(user.id),
        &action,
        &format!("uplink/{id}"),
        Some(&detail),
    )
    .await?;
    tx.commit().await?;
    Ok(())
}

/// Audits what was done with package `id` outside the database (`uplink.download`,
/// `uplink.transmit`, `uplink.transmit_failed`) as `user`, with `detail`, in a write
/// transaction of its own.
pub async fn record(pool: &Pool, user: i64, action: &str, id: i64, detail: &str) -> AppResult<()> {
    let mut tx = db::begin_write(pool).await?;
    let object = format!("uplink/{id}");
    audit(&mut tx, Some(user), action, &object, Some(detail)).await?;
    tx.commit().await?;
    Ok(())
}
