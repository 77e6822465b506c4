//! Whether the pass's bias estimates agree: the scalar calibration, the batch, the filter and
//! the smoother each estimate the bias, and a disagreement beyond their combined σ means one
//! of them (or the model they share) is wrong, which the uplink gate refuses.
use super::solution::{a3, Solution};
use super::CONSISTENT_MAX_Z_SIGMA;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// One pair of bias estimates compared against their combined σ.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConsistencyPair {
    pub a: String,
    pub b: String,
    /// `b − a` [nT].
    #[serde(rename = "difference_nT")]
    pub difference_nt: [f64; 3],
    /// `√(σ_a² + σ_b²)` [nT].
    #[serde(rename = "sigma_nT")]
    pub sigma_nt: [f64; 3],
    pub max_z: f64,
    pub consistent: bool,
}

/// Whether the bias estimates agree: `verdict` is `consistent`, or `inconsistent` with the
/// pairs that differ beyond 3σ in `disagreeing`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Consistency {
    pub verdict: String,
    pub disagreeing: Vec<String>,
    pub pairs: Vec<ConsistencyPair>,
}

/// A named bias estimate and its per-axis 1σ [nT].
pub type BiasEstimate<'a> = (&'a str, Vector3<f64>, Vector3<f64>);

/// Compares bias estimates pairwise: `|b − a| ≤ 3·√(σ_a² + σ_b²)` on every axis. The
/// estimates share data, so the combined σ of independent errors is conservative for the
/// batch–filter pairs; a disagreement beyond it is real.
pub fn consistency(groups: &[&[BiasEstimate]]) -> Consistency {
    let mut pairs = Vec::new();
    for group in groups {
        for (i, (na, a, sa)) in group.iter().enumerate() {
            for (nb, b, sb) in &group[i + 1..] {
                let d = b - a;
                let sigma = Vector3::from_fn(|k, _| (sa[k].powi(2) + sb[k].powi(2)).sqrt());
                let max_z = (0..3).map(|k| d[k].abs() / sigma[k]).fold(0.0, f64::max);
                pairs.push(ConsistencyPair {
                    a: (*na).into(),
                    b: (*nb).into(),
                    difference_nt: a3(&d),
                    sigma_nt: a3(&sigma),
                    max_z,
                    consistent: max_z <= CONSISTENT_MAX_Z_SIGMA,
                });
            }
        }
    }
    let disagreeing: Vec<String> = pairs
        .iter()
        .filter(|p| !p.consistent)
        .map(|p| format!("{} vs {} ({:.1}σ)", p.a, p.b, p.max_z))
        .collect();
    Consistency {
        verdict: if disagreeing.is_empty() {
            "consistent".into()
        } else {
            "inconsistent".into()
        },
        disagreeing,
        pairs,
    }
}

/// The bias estimates of one chain in the raw magnetometer frame (scale correction undone,
/// `m·b`), with their 1σ [nT].
pub(super) struct BiasEstimates {
    /// The batch's bias at the pass's start, and `√diag(m·P·mᵀ)`.
    pub batch: Vector3<f64>,
    pub batch_sigma: Vector3<f64>,
    /// The batch's bias after its last step (or at the end of its drift).
    pub batch_final: Vector3<f64>,
    pub batch_final_sigma: Vector3<f64>,
    /// The scalar calibration's (the 9-parameter one where its `D` was applied).
    pub calibration: Vector3<f64>,
    pub calibration_sigma: Vector3<f64>,
    /// The filter's at the last sample and the smoother's at the first.
    pub ekf_final: Vector3<f64>,
    pub smoother_initial: Vector3<f64>,
}

impl BiasEstimates {
    pub(super) fn of(s: &Solution) -> Self {
        let (m, batch) = (s.m, s.batch);
        let bias_cov = m * batch.covariance.view((6, 6), (3, 3)).clone_owned() * m.transpose();
        let (calibration, calibration_sigma) = match s.full.filter(|_| s.scale_applied) {
            Some(f) => (
                f.bias_nt,
                Vector3::from_fn(|i, _| f.covariance[(i, i)].max(0.0).sqrt()),
            ),
            None => (s.cal.bias_nt, s.cal.bias_sigma_nt),
        };
        let final_cov = m * batch.final_mag_bias_covariance * m.transpose();
        let last = s.ekf.filtered.last().expect("non-empty pass");
        Self {
            batch: m * batch.mag_bias_nt,
            batch_sigma: Vector3::from_fn(|i, _| bias_cov[(i, i)].max(0.0).sqrt()),
            batch_final: m * batch.final_mag_bias_nt,
            batch_final_sigma: Vector3::from_fn(|i, _| final_cov[(i, i)].max(0.0).sqrt()),
            calibration,
            calibration_sigma,
            ekf_final: m * last.mag_bias_nt,
            smoother_initial: m * s.ekf.smoothed[0].mag_bias_nt,
        }
    }
}

/// The consistency of one chain's estimates. With the bias constant, all four estimate the
/// same thing; with steps, the start of the pass (batch before the first step, smoother at the
/// first sample) and its end (batch after the last step, filter at the last sample) are
/// compared separately, and the scalar calibration (a constant bias) is left out. With a
/// drift, each estimate is taken at its own epoch, the batch's σ widened by its line's misfit.
pub(super) fn compare(s: &Solution, e: &BiasEstimates) -> Consistency {
    let last_sigma = s
        .ekf
        .filtered
        .last()
        .expect("non-empty pass")
        .mag_bias_sigma_nt;
    let first_sigma = s.ekf.smoothed[0].mag_bias_sigma_nt;
    if s.batch.bias_drift.is_some() {
        compare_drifting(s, e)
    } else if s.batch.bias_steps.is_empty() {
        consistency(&[&[
            ("calibration", e.calibration, e.calibration_sigma),
            ("batch", e.batch, e.batch_sigma),
            ("ekf_final", e.ekf_final, last_sigma),
            ("smoother_initial", e.smoother_initial, first_sigma),
        ]])
    } else {
        consistency(&[
            &[
                ("batch_initial", e.batch, e.batch_sigma),
                ("smoother_initial", e.smoother_initial, first_sigma),
            ],
            &[
                ("batch_final", e.batch_final, e.batch_final_sigma),
                ("ekf_final", e.ekf_final, last_sigma),
            ],
        ])
    }
}

/// Each estimate of a drifting bias at its own epoch: the batch at the first sample against the
/// smoother there, at the last against the filter there, and its mean over the pass (the epoch
/// a constant-bias calibration sees, `b₀ + r·t̄`) against the calibration.
fn compare_drifting(s: &Solution, e: &BiasEstimates) -> Consistency {
    let (m, batch, ekf) = (s.m, s.batch, s.ekf);
    let d = batch.bias_drift.as_ref().expect("a drifting batch");
    let n = s.pass.len().max(1);
    let mean_h = d.sample_hours.iter().sum::<f64>() / n as f64;
    let mut sel = nalgebra::DMatrix::zeros(3, batch.covariance.nrows());
    let da = batch
        .parameter_names
        .iter()
        .position(|p| p == "bias_drift_x_nT_per_h")
        .unwrap_or(0);
    for r in 0..3 {
        sel[(r, 6 + r)] = 1.0;
        sel[(r, da + r)] = mean_h;
    }
    let mean_cov =
        m * (&sel * &batch.covariance * sel.transpose()).fixed_view::<3, 3>(0, 0) * m.transpose();
    let batch_mean = m * (batch.mag_bias_nt + d.rate_nt_per_h * mean_h);
    let batch_mean_sigma = Vector3::from_fn(|i, _| mean_cov[(i, i)].max(0.0).sqrt());
    // A real drift is not quite a line (a thermal term at the orbit's period): the RMS
    // between the smoother's bias and the batch's line over the pass is the line's own
    // error, added to the batch's σ (conservatively: it holds the smoother's noise too).
    let adequacy = Vector3::from_fn(|i, _| {
        let sq: f64 = ekf
            .smoothed
            .iter()
            .enumerate()
            .map(|(k, st)| (m * (st.mag_bias_nt - batch.bias_at_nt(k)))[i].powi(2))
            .sum();
        (sq / n as f64).sqrt()
    });
    let widen = |sigma: Vector3<f64>| sigma.zip_map(&adequacy, |a, b| a.hypot(b));
    let last_sigma = ekf
        .filtered
        .last()
        .expect("non-empty pass")
        .mag_bias_sigma_nt;
    consistency(&[
        &[
            ("batch_initial", e.batch, widen(e.batch_sigma)),
            (
                "smoother_initial",
                e.smoother_initial,
                ekf.smoothed[0].mag_bias_sigma_nt,
            ),
        ],
        &[
            ("batch_final", e.batch_final, widen(e.batch_final_sigma)),
            ("ekf_final", e.ekf_final, last_sigma),
        ],
        &[
            ("calibration", e.calibration, e.calibration_sigma),
            ("batch_mean", batch_mean, widen(batch_mean_sigma)),
        ],
    ])
}
