//! Multi-pass calibrations (docs/calibrations.md): the span a calibration may cover, the result
//! document built from the estimator's pooled fit, its consistency with the latest batch run,
//! and what the uplink gate may take from it (`source = "multi_pass"`).
use super::runs::RunStatus;
use crate::domain::{RuleError, RuleResult};
use estimator::calibration::multi_pass::{MultiPass, PassOutcome};
use serde::Serialize;
use serde_json::{json, Value};

/// The longest span a calibration may cover [days].
pub const MAX_SPAN_DAYS: i64 = 31;
/// The pooled bias agrees with a run's batch bias when no axis differs by more than this many
/// combined σ.
pub const CONSISTENT_SIGMAS: f64 = 3.0;
/// The gate refuses a calibration whose residual exceeds the satellite's magnetometer noise by
/// this factor (the model does not explain the field), as the calibration-only runs do.
pub const RESIDUAL_NOISE_RATIO: f64 = 1.5;
/// Passes the gate wants in the pool (one pass is a calibration-only run's business).
pub const MIN_PASSES_FOR_UPLINK: usize = 2;
/// What the result's `source` and the uplink's bias source say.
pub const SOURCE: &str = "multi_pass";

/// The span `[from, to)` in the stored form (RFC 3339 UTC with milliseconds), or 422 naming
/// the field: both must be RFC 3339 times, `to` after `from`, at most [`MAX_SPAN_DAYS`] apart.
pub fn span(from: &str, to: &str) -> RuleResult<(String, String)> {
    let parse = |v: &str, name: &str| {
        estimator::time::parse_utc(v).map_err(|_| {
            RuleError::invalid(format!(
                "`{name}` must be an RFC 3339 time such as 2019-10-24T00:00:00Z, not `{v}`"
            ))
            .field(name)
        })
    };
    let (f, t) = (parse(from, "from")?, parse(to, "to")?);
    if t <= f {
        return Err(
            RuleError::invalid(format!("`to` ({to}) must be after `from` ({from})")).field("to"),
        );
    }
    let days = (t - f).num_milliseconds() as f64 / 86_400e3;
    if days > MAX_SPAN_DAYS as f64 {
        return Err(RuleError::invalid(format!(
            "the span from `from` to `to` is {days:.1} days; at most {MAX_SPAN_DAYS}"
        ))
        .field("to"));
    }
    Ok((
        estimator::time::format_utc(&f),
        estimator::time::format_utc(&t),
    ))
}

/// What the result says of a pass besides the estimator's outcome.
#[derive(Debug, Clone)]
pub struct PassMeta {
    pub pass_id: i64,
    pub station_id: Option<i64>,
    pub start_utc: Option<String>,
    /// The sample time of each calibration reading (index of the estimator's pairs).
    pub reading_times: Vec<String>,
}

/// A pass the service could not pair with the field model (no TLE, or the orbit failed).
#[derive(Debug, Clone)]
pub struct NoOrbit {
    pub meta: PassMeta,
    pub samples: i64,
    pub detail: String,
}

#[derive(Serialize)]
struct PassEntry<'a> {
    pass_id: i64,
    station_id: Option<i64>,
    start_utc: Option<&'a str>,
    #[serde(flatten)]
    outcome: &'a PassOutcome,
}

/// The latest succeeded full run of a satellite: its batch bias and σ [nT].
#[derive(Debug, Clone)]
pub struct BatchRun {
    pub run_id: i64,
    pub pass_id: i64,
    pub pass_start_utc: Option<String>,
    pub mag_bias_nt: [f64; 3],
    pub mag_bias_sigma_nt: [f64; 3],
}

/// The comparison with the latest succeeded full run's batch bias: `z = (b_cal − b_run) /
/// √(σ_cal² + σ_run²)` per axis, consistent at ≤ [`CONSISTENT_SIGMAS`]; a note instead where
/// the satellite has no such run.
pub fn consistency(bias: &[f64; 3], sigma: &[f64; 3], run: Option<&BatchRun>) -> Value {
    let Some(BatchRun {
        run_id,
        pass_id,
        pass_start_utc: start,
        mag_bias_nt: b,
        mag_bias_sigma_nt: s,
    }) = run
    else {
        return json!({
            "run_id": null,
            "consistent": null,
            "reason": "the satellite has no succeeded full run (with a batch) to compare with",
        });
    };
    let z: Vec<f64> = (0..3)
        .map(|i| (bias[i] - b[i]) / sigma[i].hypot(s[i]))
        .collect();
    let max = z.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    json!({
        "run_id": run_id,
        "pass_id": pass_id,
        "pass_start_utc": start,
        "run_mag_bias_nT": b,
        "run_mag_bias_sigma_nT": s,
        "z": z,
        "max_abs_z": max,
        "consistent": max.is_finite() && max <= CONSISTENT_SIGMAS,
    })
}

/// A run summary's batch bias and σ, where it is a full run.
pub fn batch_bias(summary: &Value) -> Option<([f64; 3], [f64; 3])> {
    let batch = summary.get("batch")?;
    let three = |key: &str| -> Option<[f64; 3]> {
        let a = batch.get(key)?.as_array()?;
        if a.len() != 3 {
            return None;
        }
        Some([a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?])
    };
    Some((three("mag_bias_nT")?, three("mag_bias_sigma_nT")?))
}

/// The result document (docs/calibrations.md) of a calibration of `satellite_id` over
/// `[from, to)`: `metas` in the order of the estimator's passes, `no_orbit` the passes that
/// never reached it, `mag_noise_nt` the satellite's magnetometer noise, `consistency` from
/// [`consistency`].
#[allow(clippy::too_many_arguments)]
pub fn document(
    satellite_id: i64,
    from: &str,
    to: &str,
    m: &MultiPass,
    metas: &[PassMeta],
    no_orbit: &[NoOrbit],
    mag_noise_nt: f64,
    consistency: Value,
) -> Value {
    let mut used = Vec::new();
    let mut set_aside = Vec::new();
    for (o, meta) in m.passes.iter().zip(metas) {
        let entry = serde_json::to_value(PassEntry {
            pass_id: meta.pass_id,
            station_id: meta.station_id,
            start_utc: meta.start_utc.as_deref(),
            outcome: o,
        })
        .unwrap_or(Value::Null);
        let mut entry = entry;
        if let Some(obj) = entry.as_object_mut() {
            obj.remove("id");
            if let Some(r) = obj.remove("set_aside") {
                obj.insert("reason".into(), r);
            }
        }
        if o.set_aside.is_some() {
            set_aside.push(entry);
        } else {
            used.push(entry);
        }
    }
    for n in no_orbit {
        set_aside.push(json!({
            "pass_id": n.meta.pass_id,
            "station_id": n.meta.station_id,
            "start_utc": n.meta.start_utc,
            "readings": n.samples,
            "used": 0,
            "reason": "no_orbit",
            "detail": n.detail,
        }));
    }
    let time_of = |pass_id: i64, index: usize| {
        metas
            .iter()
            .find(|p| p.pass_id == pass_id)
            .and_then(|p| p.reading_times.get(index).cloned())
    };
    let readings: Vec<Value> = m
        .readings_set_aside
        .iter()
        .map(|r| {
            json!({
                "pass_id": r.pass_id,
                "index": r.index,
                "time_utc": time_of(r.pass_id, r.index),
                "residual_nT": r.residual_nt,
            })
        })
        .collect();
    let mut unobservable = serde_json::Map::new();
    if let Some(why) = &m.scale_unobservable {
        unobservable.insert("scale_factors".into(), Value::String(why.clone()));
    }
    let scale = m.scale.as_ref().map(|(d, s)| {
        json!({
            "D": [[d[(0, 0)], d[(0, 1)], d[(0, 2)]], [d[(1, 0)], d[(1, 1)], d[(1, 2)]], [d[(2, 0)], d[(2, 1)], d[(2, 2)]]],
            "sigma": s,
            "applied": m.scale_applied,
        })
    });
    let c = &m.bias_covariance;
    json!({
        "estimator_version": estimator::pipeline::ESTIMATOR_VERSION,
        "source": SOURCE,
        "satellite_id": satellite_id,
        "from": from,
        "to": to,
        "mag_bias_nT": [m.bias_nt.x, m.bias_nt.y, m.bias_nt.z],
        "mag_bias_sigma_nT": [m.bias_sigma_nt.x, m.bias_sigma_nt.y, m.bias_sigma_nt.z],
        "mag_bias_covariance_nT2": [[c[(0, 0)], c[(0, 1)], c[(0, 2)]], [c[(1, 0)], c[(1, 1)], c[(1, 2)]], [c[(2, 0)], c[(2, 1)], c[(2, 2)]]],
        "scale": scale,
        "unobservable": unobservable,
        "residual_rms_nT": m.residual_rms_nt,
        "mag_noise_nT": mag_noise_nt,
        "samples": m.samples,
        "passes_used": used,
        "passes_set_aside": set_aside,
        "readings_set_aside": readings,
        "rounds": m.rounds,
        "warnings": m.warnings,
        "consistency": consistency,
    })
}

/// The bias a multi-pass calibration offers the uplink.
#[derive(Debug, Clone, PartialEq)]
pub struct MultiPassBias {
    pub calibration_id: i64,
    /// Always [`SOURCE`] (`"multi_pass"`).
    pub source: &'static str,
    pub mag_bias_nt: [f64; 3],
    pub mag_bias_sigma_nt: [f64; 3],
    /// The span it holds for, `[from, to)` (RFC 3339).
    pub from_utc: String,
    pub to_utc: String,
    pub passes: usize,
    pub samples: usize,
}

/// The bias and σ a multi-pass calibration may send up, or 422 (field `calibration_id`) with
/// every reason not to in `reasons`: it must have succeeded; its document must be readable with
/// finite σ; it must pool at least [`MIN_PASSES_FOR_UPLINK`] passes; no pass it could not judge
/// may remain (`warnings`); its residual must be within [`RESIDUAL_NOISE_RATIO`]× the
/// magnetometer noise; and it must agree with the latest full run's batch bias where there is
/// one (`consistency.consistent`). The σ limits are the caller's (the uplink's `Limits`).
pub fn multi_pass_bias(
    calibration_id: i64,
    status: RunStatus,
    result: Option<&Value>,
) -> RuleResult<MultiPassBias> {
    let refuse = |reasons: Vec<String>| {
        RuleError::invalid(format!(
            "calibration {calibration_id} cannot give the uplink's bias: {}",
            reasons.join("; ")
        ))
        .field("calibration_id")
        .reasons(reasons)
    };
    if status != RunStatus::Succeeded {
        return Err(refuse(vec![format!(
            "calibration {calibration_id} is {status}, not succeeded"
        )]));
    }
    let Some(r) = result else {
        return Err(refuse(vec!["it has no result document".into()]));
    };
    let three = |key: &str| -> Option<[f64; 3]> {
        let a = r.get(key)?.as_array()?;
        if a.len() != 3 {
            return None;
        }
        Some([a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?])
    };
    let (Some(bias), Some(sigma)) = (three("mag_bias_nT"), three("mag_bias_sigma_nT")) else {
        return Err(refuse(vec![
            "its document has no finite mag_bias_nT and mag_bias_sigma_nT".into(),
        ]));
    };
    let mut reasons = Vec::new();
    if bias.iter().chain(&sigma).any(|v| !v.is_finite()) || sigma.iter().any(|s| *s <= 0.0) {
        reasons.push(format!(
            "its bias or σ is not a finite positive number: {bias:?} ± {sigma:?}"
        ));
    }
    let passes = r
        .get("passes_used")
        .and_then(Value::as_array)
        .map_or(0, Vec::len);
    if passes < MIN_PASSES_FOR_UPLINK {
        reasons.push(format!(
            "it pools {passes} pass(es), at least {MIN_PASSES_FOR_UPLINK} needed (a single pass's bias comes from its run)"
        ));
    }
    if let Some(w) = r.get("warnings").and_then(Value::as_array) {
        for w in w {
            reasons.push(format!("unresolved: {}", w.as_str().unwrap_or("?")));
        }
    }
    let rms = r.get("residual_rms_nT").and_then(Value::as_f64);
    let noise = r.get("mag_noise_nT").and_then(Value::as_f64);
    match (rms, noise) {
        (Some(rms), Some(noise)) if rms <= RESIDUAL_NOISE_RATIO * noise => {}
        (Some(rms), Some(noise)) => reasons.push(format!(
            "its residual is {rms:.0} nT, {:.1}× the magnetometer noise of {noise:.0} nT (at most {RESIDUAL_NOISE_RATIO}×): the model does not explain the field",
            rms / noise
        )),
        _ => reasons.push("its document has no residual_rms_nT and mag_noise_nT".into()),
    }
    let c = r.get("consistency");
    if c.and_then(|c| c.get("consistent")).and_then(Value::as_bool) == Some(false) {
        let c = c.expect("checked above");
        reasons.push(format!(
            "it disagrees with run {}'s batch bias by {:.1}σ (at most {CONSISTENT_SIGMAS}): the bias may have changed between them",
            c.get("run_id").unwrap_or(&Value::Null),
            c.get("max_abs_z").and_then(Value::as_f64).unwrap_or(f64::NAN)
        ));
    }
    if !reasons.is_empty() {
        return Err(refuse(reasons));
    }
    let text = |key: &str| {
        r.get(key)
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string()
    };
    Ok(MultiPassBias {
        calibration_id,
        source: SOURCE,
        mag_bias_nt: bias,
        mag_bias_sigma_nt: sigma,
        from_utc: text("from"),
        to_utc: text("to"),
        passes,
        samples: r.get("samples").and_then(Value::as_u64).unwrap_or(0) as usize,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_span_is_checked_naming_the_field() {
        let (f, t) = span("2019-10-24T00:00:00Z", "2019-10-25T00:00:00Z").unwrap();
        assert_eq!(
            (f.as_str(), t.as_str()),
            ("2019-10-24T00:00:00.000Z", "2019-10-25T00:00:00.000Z")
        );
        for (from, to, field) in [
            ("yesterday", "2019-10-25T00:00:00Z", "from"),
            ("2019-10-24T00:00:00Z", "2019-13-01T00:00:00Z", "to"),
            ("2019-10-24T00:00:00Z", "2019-10-24T00:00:00Z", "to"),
            ("2019-10-24T00:00:00Z", "2019-11-25T00:00:00Z", "to"),
        ] {
            let e = span(from, to).unwrap_err();
            assert_eq!(e.kind, crate::domain::RuleKind::Invalid);
            assert_eq!(e.field.as_deref(), Some(field), "{from} {to}: {}", e.detail);
        }
        assert!(span("2019-10-01T00:00:00Z", "2019-11-01T00:00:00Z").is_ok());
    }

    fn good() -> Value {
        json!({
            "from": "2019-10-24T00:00:00.000Z", "to": "2019-10-25T00:00:00.000Z",
            "mag_bias_nT": [4980.0, -560.0, -4710.0], "mag_bias_sigma_nT": [45.0, 44.0, 47.0],
            "residual_rms_nT": 301.0, "mag_noise_nT": 300.0, "samples": 168,
            "passes_used": [{"pass_id": 1}, {"pass_id": 2}], "warnings": [],
            "consistency": {"run_id": 9, "consistent": true, "max_abs_z": 0.4},
        })
    }

    #[test]
    fn the_gate_gives_the_bias_or_every_reason() {
        let b = multi_pass_bias(3, RunStatus::Succeeded, Some(&good())).unwrap();
        assert_eq!(b.source, "multi_pass");
        assert_eq!(b.mag_bias_nt, [4980.0, -560.0, -4710.0]);
        assert_eq!((b.passes, b.samples), (2, 168));
        let e = multi_pass_bias(3, RunStatus::Running, Some(&good())).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("calibration_id"));
        let mut bad = good();
        bad["passes_used"] = json!([{"pass_id": 1}]);
        bad["warnings"] = json!(["pass 2 looks wrong"]);
        bad["residual_rms_nT"] = json!(900.0);
        bad["consistency"] = json!({"run_id": 9, "consistent": false, "max_abs_z": 7.5});
        let e = multi_pass_bias(3, RunStatus::Succeeded, Some(&bad)).unwrap_err();
        assert_eq!(e.reasons.len(), 4, "{:?}", e.reasons);
        assert!(e.reasons[3].contains("run 9"), "{:?}", e.reasons);
        // No full run to compare with is not a reason.
        let mut none = good();
        none["consistency"] = json!({"run_id": null, "consistent": null});
        assert!(multi_pass_bias(3, RunStatus::Succeeded, Some(&none)).is_ok());
    }

    #[test]
    fn consistency_is_z_per_axis() {
        let run = BatchRun {
            run_id: 4,
            pass_id: 2,
            pass_start_utc: None,
            mag_bias_nt: [0.0; 3],
            mag_bias_sigma_nt: [40.0; 3],
        };
        let c = consistency(&[100.0, 0.0, 0.0], &[30.0, 30.0, 30.0], Some(&run));
        assert_eq!(c["z"][0], 2.0);
        assert_eq!(c["consistent"], true);
        let c = consistency(&[300.0, 0.0, 0.0], &[30.0, 30.0, 30.0], Some(&run));
        assert_eq!(c["consistent"], false);
        assert!(consistency(&[0.0; 3], &[1.0; 3], None)["run_id"].is_null());
    }
}
