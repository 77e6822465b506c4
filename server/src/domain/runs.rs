//! Reconstruction runs: their states, what they were asked to do, and the comparison of two
//! results (differences in σ units, and the attitude difference from quaternion algebra).
use estimator::pipeline::{Options, Satellite};
use serde::{Deserialize, Serialize};
use serde_json::{json, Map, Value};

/// Where a run is in the queue.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema, sqlx::Type,
)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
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

/// A JSON array of three numbers.
pub fn vec3(v: &Value) -> Option<[f64; 3]> {
    let a = v.as_array()?;
    Some([
        a.first()?.as_f64()?,
        a.get(1)?.as_f64()?,
        a.get(2)?.as_f64()?,
    ])
}

/// Estimates compared with their σ: (name in the answer, value pointer, σ pointer).
const VECTOR_ESTIMATES: [(&str, &str, &str); 5] = [
    (
        "calibration.mag_bias_nT",
        "/calibration/mag_bias_nT",
        "/calibration/mag_bias_sigma_nT",
    ),
    (
        "batch.mag_bias_nT",
        "/batch/mag_bias_nT",
        "/batch/mag_bias_sigma_nT",
    ),
    (
        "batch.initial_omega_abs_dps",
        "/batch/initial_omega_abs_dps",
        "/batch/initial_omega_sigma_dps",
    ),
    ("gyro_bias_dps", "/gyro_bias_dps", "/gyro_bias_sigma_dps"),
    (
        "ekf.final_mag_bias_nT",
        "/ekf/final_mag_bias_nT",
        "/ekf/final_mag_bias_sigma_nT",
    ),
];

/// Scalar figures compared without σ.
const SCALAR_FIGURES: [(&str, &str); 2] = [
    ("batch.residual_rms_nT", "/batch/residual_rms_nT"),
    ("batch.attitude_sigma_deg", "/batch/attitude_sigma_deg"),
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
pub fn attitude_difference_deg(qa: &[Value], qb: &[Value]) -> Option<(f64, f64)> {
    let numbers = |q: &Value| -> Option<Vec<f64>> {
        Some(q.as_array()?.iter().filter_map(Value::as_f64).collect())
    };
    let angles: Vec<f64> = qa
        .iter()
        .zip(qb)
        .filter_map(|(x, y)| Some(attitude_angle_deg(&numbers(x)?, &numbers(y)?)))
        .collect();
    if angles.is_empty() {
        return None;
    }
    let rms = (angles.iter().map(|a| a * a).sum::<f64>() / angles.len() as f64).sqrt();
    Some((rms, angles.iter().copied().fold(0.0, f64::max)))
}

/// The differences of two result documents (b − a): every estimate both have, with σ.
pub fn compare(ra: &Value, rb: &Value) -> Map<String, Value> {
    let mut out = Map::new();
    let get = |r: &Value, p: &str| r.pointer(p).and_then(vec3);
    for (name, value, sigma) in VECTOR_ESTIMATES {
        if let (Some(va), Some(vb), Some(sa), Some(sb)) = (
            get(ra, value),
            get(rb, value),
            get(ra, sigma),
            get(rb, sigma),
        ) {
            out.insert(name.into(), vector_difference(va, vb, sa, sb));
        }
    }
    for (name, p) in SCALAR_FIGURES {
        if let (Some(x), Some(y)) = (
            ra.pointer(p).and_then(Value::as_f64),
            rb.pointer(p).and_then(Value::as_f64),
        ) {
            out.insert(name.into(), json!({"a": x, "b": y, "difference": y - x}));
        }
    }
    let series = |r: &'_ Value| {
        r.pointer("/series/batch_q")
            .and_then(Value::as_array)
            .cloned()
    };
    if let (Some(qa), Some(qb)) = (series(ra), series(rb)) {
        if let Some((rms, max)) = attitude_difference_deg(&qa, &qb) {
            out.insert(
                "batch.attitude_difference_deg".into(),
                json!({"rms": rms, "max": max}),
            );
        }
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
