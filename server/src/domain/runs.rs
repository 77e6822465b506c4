//! Reconstruction runs: their states, what they were asked to do, and the comparison of two
//! results (differences in σ units, and the attitude difference from quaternion algebra).
use crate::domain::{RuleError, RuleResult};
use estimator::pipeline::{Options, Report, Satellite};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};

/// Where a run is in the queue.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunStatus {
    Queued,
    Running,
    Succeeded,
    Failed,
}

impl RunStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            RunStatus::Queued => "queued",
            RunStatus::Running => "running",
            RunStatus::Succeeded => "succeeded",
            RunStatus::Failed => "failed",
        }
    }
}

impl std::fmt::Display for RunStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a run was asked to do, stored with it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunParams {
    pub satellite: Satellite,
    pub options: Options,
}

/// A run's stored result document read through the estimator's type. A document this
/// estimator cannot read (an older version's, or a σ that was not a finite number and so was
/// stored as `null`) is refused, naming the run, and asks for a rerun; never a default.
pub fn stored_report(run_id: i64, result: &Value) -> RuleResult<Report> {
    let refuse = |detail: String| RuleError::invalid(detail).field("run_id");
    let version = result
        .get("estimator_version")
        .and_then(Value::as_str)
        .unwrap_or("?");
    if result.get("uplink").is_none() || result.get("consistency").is_none() {
        return Err(refuse(format!(
            "run {run_id} predates the consistency checks ({version}); rerun it"
        )));
    }
    Report::deserialize(result).map_err(|e| {
        refuse(format!(
            "run {run_id}'s stored result is not one this estimator reads ({version}: {e}); rerun it"
        ))
    })
}

/// A value and its σ in a result.
type Estimate = fn(&Report) -> Option<([f64; 3], [f64; 3])>;

/// Estimates compared with their σ: (name in the answer, value and σ).
const VECTOR_ESTIMATES: [(&str, Estimate); 5] = [
    ("calibration.mag_bias_nT", |r| {
        Some((r.calibration.mag_bias_nt, r.calibration.mag_bias_sigma_nt))
    }),
    ("batch.mag_bias_nT", |r| {
        let b = r.batch.as_ref()?;
        Some((b.mag_bias_nt, b.mag_bias_sigma_nt))
    }),
    ("batch.initial_omega_abs_dps", |r| {
        let b = r.batch.as_ref()?;
        Some((b.initial_omega_abs_dps, b.initial_omega_sigma_dps))
    }),
    ("gyro_bias_dps", |r| {
        Some((r.gyro_bias_dps?, r.gyro_bias_sigma_dps?))
    }),
    ("ekf.final_mag_bias_nT", |r| {
        let e = r.ekf.as_ref()?;
        Some((e.final_mag_bias_nt, e.final_mag_bias_sigma_nt))
    }),
];

/// A figure of a result (None where the run has no batch).
type Figure = fn(&Report) -> Option<f64>;

/// Scalar figures compared without σ.
const SCALAR_FIGURES: [(&str, Figure); 3] = [
    ("calibration.residual_rms_nT", |r| {
        Some(r.calibration.residual_rms_nt)
    }),
    ("batch.residual_rms_nT", |r| {
        Some(r.batch.as_ref()?.residual_rms_nt)
    }),
    ("batch.attitude_sigma_deg", |r| {
        Some(r.batch.as_ref()?.attitude_sigma_deg)
    }),
];

/// b − a per axis with the combined σ and the difference in σ units (NaN where σ is 0).
fn vector_difference(va: [f64; 3], vb: [f64; 3], sa: [f64; 3], sb: [f64; 3]) -> Value {
    let diff: Vec<f64> = (0..3).map(|i| vb[i] - va[i]).collect();
    let sig: Vec<f64> = (0..3)
        .map(|i| (sa[i] * sa[i] + sb[i] * sb[i]).sqrt())
        .collect();
    let z: Vec<f64> = (0..3)
        .map(|i| {
            if sig[i] > 0.0 {
                diff[i] / sig[i]
            } else {
                f64::NAN
            }
        })
        .collect();
    json!({"a": va, "b": vb, "difference": diff, "sigma": sig, "z": z})
}

/// The rotation angle between two attitudes given as unit quaternions (either sign):
/// `2·acos(|q_a·q_b|)` [deg] (CONVENTIONS.md, Attitude).
pub fn attitude_angle_deg(qa: &[f64], qb: &[f64]) -> f64 {
    let dot: f64 = qa.iter().zip(qb).map(|(a, b)| a * b).sum();
    2.0 * dot.abs().min(1.0).acos().to_degrees()
}

/// RMS and largest attitude difference over the samples both series have, if any.
pub fn attitude_difference_deg(qa: &[[f64; 4]], qb: &[[f64; 4]]) -> Option<(f64, f64)> {
    let angles: Vec<f64> = qa
        .iter()
        .zip(qb)
        .map(|(x, y)| attitude_angle_deg(x, y))
        .collect();
    if angles.is_empty() {
        return None;
    }
    let rms = (angles.iter().map(|a| a * a).sum::<f64>() / angles.len() as f64).sqrt();
    Some((rms, angles.iter().copied().fold(0.0, f64::max)))
}

/// The differences of two results (b − a): every estimate both have, with σ.
pub fn compare(ra: &Report, rb: &Report) -> Map<String, Value> {
    let mut out = Map::new();
    for (name, estimate) in VECTOR_ESTIMATES {
        if let (Some((va, sa)), Some((vb, sb))) = (estimate(ra), estimate(rb)) {
            out.insert(name.into(), vector_difference(va, vb, sa, sb));
        }
    }
    for (name, figure) in SCALAR_FIGURES {
        if let (Some(x), Some(y)) = (figure(ra), figure(rb)) {
            out.insert(name.into(), json!({"a": x, "b": y, "difference": y - x}));
        }
    }
    let (qa, qb) = (&ra.series.batch_q, &rb.series.batch_q);
    if let Some((rms, max)) = attitude_difference_deg(qa, qb) {
        out.insert(
            "batch.attitude_difference_deg".into(),
            json!({"rms": rms, "max": max}),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attitude_angle_ignores_the_quaternion_sign() {
        let q = [0.0, 0.0, (0.05f64).sin(), (0.05f64).cos()];
        let minus: Vec<f64> = q.iter().map(|x| -x).collect();
        assert!(attitude_angle_deg(&q, &minus) < 1e-6);
        let id = [0.0, 0.0, 0.0, 1.0];
        assert!((attitude_angle_deg(&q, &id) - 0.1f64.to_degrees()).abs() < 1e-9);
    }
}
