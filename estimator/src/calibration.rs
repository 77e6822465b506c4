//! Attitude-independent magnetometer calibration against the model field magnitude (scalar
//! calibration), as the seed did for SiriusSat-1: `|B_meas − ΔB| = |B_IGRF|`.
//!
//! Start: the centred TWOSTEP estimate (Alonso & Shuster, *TWOSTEP: A fast robust algorithm for
//! attitude-independent magnetometer-bias determination*, J. Astronaut. Sci. 50(4), 2002):
//! `z_k = |B_k|² − |R_k|² = 2·B_kᵀ·b − |b|² + v_k`, centred to remove `|b|²`, solved linearly.
//! Then Gauss–Newton/LM on the exact residual `|B_k − b| − |R_k|`. The full calibration also
//! estimates `D` (scale factors and non-orthogonality, symmetric) in
//! `B_meas = (I + D)·B + b` (Alonso & Shuster, *Complete linear attitude-independent
//! magnetometer calibration*, 2002), when the pass observes it.
use crate::error::{Error, Result};
use crate::least_squares::{covariance, not_converged, solve, Normal, Problem, Settings};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Result of a scalar calibration.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Bias ΔB in body axes [nT].
    pub bias_nt: Vector3<f64>,
    /// 1σ of each bias component [nT].
    pub bias_sigma_nt: Vector3<f64>,
    /// `D` of `B_meas = (I + D)·B + ΔB` (zero for the bias-only calibration).
    pub scale: Matrix3<f64>,
    /// 1σ of the six independent elements of `D` (D11, D22, D33, D12, D13, D23), if estimated.
    pub scale_sigma: Option<[f64; 6]>,
    /// Full parameter covariance (bias first, then D's elements) [nT², –].
    pub covariance: DMatrix<f64>,
    /// RMS of `|B_meas − ΔB| − |B_IGRF|` [nT].
    pub residual_rms_nt: f64,
    pub iterations: usize,
    pub samples: usize,
}

struct Scalar<'a> {
    meas: &'a [Vector3<f64>],
    reference: &'a [f64],
    full: bool,
}

fn d_of(x: &DVector<f64>) -> Matrix3<f64> {
    if x.len() < 9 {
        return Matrix3::zeros();
    }
    Matrix3::new(x[3], x[6], x[7], x[6], x[4], x[8], x[7], x[8], x[5])
}

impl Scalar<'_> {
    /// Residual and its gradient for sample k: `r = |(I + D)⁻¹(B − b)| − R`.
    fn residual(&self, x: &DVector<f64>, k: usize) -> Option<(f64, [f64; 9])> {
        let b = Vector3::new(x[0], x[1], x[2]);
        let m = Matrix3::identity() + d_of(x);
        let lu = m.lu();
        let y = self.meas[k] - b;
        let c = lu.solve(&y)?; // corrected field
        let n = c.norm();
        let r = n - self.reference[k];
        let u = c / n;
        // ∂r/∂b = −uᵀ(I+D)⁻¹; ∂r/∂D_ij = −uᵀ(I+D)⁻¹ E_ij c.
        let w = m.transpose().lu().solve(&u)?; // (I+D)⁻ᵀ·u
        let mut g = [0.0; 9];
        g[0] = -w.x;
        g[1] = -w.y;
        g[2] = -w.z;
        if self.full {
            g[3] = -w.x * c.x;
            g[4] = -w.y * c.y;
            g[5] = -w.z * c.z;
            g[6] = -(w.x * c.y + w.y * c.x);
            g[7] = -(w.x * c.z + w.z * c.x);
            g[8] = -(w.y * c.z + w.z * c.y);
        }
        Some((r, g))
    }
}

impl Problem for Scalar<'_> {
    fn linearize(&mut self, x: &DVector<f64>) -> Result<Normal> {
        let n = x.len();
        let mut jtj = DMatrix::zeros(n, n);
        let mut jtr = DVector::zeros(n);
        let mut cost = 0.0;
        for k in 0..self.meas.len() {
            let (r, g) = self.residual(x, k).ok_or(Error::NotObservable {
                what: "scale factors",
                reason: "I + D became singular".into(),
            })?;
            cost += r * r;
            for i in 0..n {
                jtr[i] += g[i] * r;
                for j in 0..n {
                    jtj[(i, j)] += g[i] * g[j];
                }
            }
        }
        Ok(Normal {
            cost,
            jtj,
            jtr,
            residuals: self.meas.len(),
        })
    }

    fn cost(&mut self, x: &DVector<f64>) -> Result<f64> {
        Ok((0..self.meas.len())
            .map(|k| self.residual(x, k).map_or(f64::INFINITY, |(r, _)| r * r))
            .sum())
    }
}

/// Centred TWOSTEP start: `(z_k − z̄) = 2·(B_k − B̄)ᵀ·b`, solved by Cholesky.
pub fn twostep_centered(meas_nt: &[Vector3<f64>], reference_nt: &[f64]) -> Result<Vector3<f64>> {
    let n = meas_nt.len() as f64;
    let z: Vec<f64> = meas_nt
        .iter()
        .zip(reference_nt)
        .map(|(b, r)| b.norm_squared() - r * r)
        .collect();
    let z_mean = z.iter().sum::<f64>() / n;
    let b_mean = meas_nt.iter().sum::<Vector3<f64>>() / n;
    let mut ata = Matrix3::zeros();
    let mut atz = Vector3::zeros();
    for (b, zk) in meas_nt.iter().zip(&z) {
        let a = (b - b_mean) * 2.0;
        ata += a * a.transpose();
        atz += a * (zk - z_mean);
    }
    ata.cholesky()
        .map(|c| c.solve(&atz))
        .ok_or(Error::NotObservable {
            what: "magnetometer bias",
            reason: "the measured field direction does not vary over the pass".into(),
        })
}

/// Scalar calibration from paired measured vectors and model magnitudes [nT]. With `full`, also
/// estimates the symmetric `D`; it is refused as not observable when its information matrix is
/// singular or its σ exceeds 10 %.
pub fn calibrate(
    meas_nt: &[Vector3<f64>],
    reference_nt: &[f64],
    full: bool,
) -> Result<Calibration> {
    let needed = if full { 30 } else { 10 };
    if meas_nt.len() < needed {
        return Err(Error::TooFewSamples {
            usable: meas_nt.len(),
            total: meas_nt.len(),
            needed,
        });
    }
    let b0 = twostep_centered(meas_nt, reference_nt)?;
    let mut x0 = DVector::from_vec(vec![b0.x, b0.y, b0.z]);
    if full {
        x0 = x0
            .push(0.0)
            .push(0.0)
            .push(0.0)
            .push(0.0)
            .push(0.0)
            .push(0.0);
    }
    let mut problem = Scalar {
        meas: meas_nt,
        reference: reference_nt,
        full,
    };
    let sol = solve(
        &mut problem,
        x0,
        &Settings {
            max_iterations: 100,
            ..Settings::default()
        },
    )?;
    let dof = (sol.normal.residuals as f64 - sol.x.len() as f64).max(1.0);
    let sigma2 = sol.normal.cost / dof;
    let rms = (sol.normal.cost / sol.normal.residuals as f64).sqrt();
    if !sol.termination.converged() {
        return Err(not_converged(&sol, rms));
    }
    let cov = covariance(&sol.normal.jtj, sigma2).ok_or(Error::NotObservable {
        what: if full {
            "scale factors"
        } else {
            "magnetometer bias"
        },
        reason: "the information matrix is singular".into(),
    })?;
    let sd = |i: usize| cov[(i, i)].max(0.0).sqrt();
    let scale_sigma = full.then(|| [sd(3), sd(4), sd(5), sd(6), sd(7), sd(8)]);
    if let Some(s) = scale_sigma {
        if s.iter().any(|v| *v > 0.1) {
            return Err(Error::NotObservable {
                what: "scale factors",
                reason: format!(
                    "σ up to {:.3} (> 0.1)",
                    s.iter().cloned().fold(0.0, f64::max)
                ),
            });
        }
    }
    Ok(Calibration {
        bias_nt: Vector3::new(sol.x[0], sol.x[1], sol.x[2]),
        bias_sigma_nt: Vector3::new(sd(0), sd(1), sd(2)),
        scale: d_of(&sol.x),
        scale_sigma,
        covariance: cov,
        residual_rms_nt: rms,
        iterations: sol.iterations,
        samples: meas_nt.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal as Gauss};

    /// Field vectors of constant-ish magnitude seen from a tumbling body.
    fn data(bias: Vector3<f64>, d: Matrix3<f64>, noise: f64) -> (Vec<Vector3<f64>>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let g = Gauss::new(0.0, noise).unwrap();
        let mut meas = Vec::new();
        let mut refs = Vec::new();
        for k in 0..3600 {
            let t = k as f64;
            let mag = 40_000.0 + 10_000.0 * (t / 900.0).sin();
            let dir = Vector3::new(
                (0.05 * t).cos() * (0.013 * t).sin(),
                (0.05 * t).sin() * (0.013 * t).sin(),
                (0.013 * t).cos(),
            );
            let b = dir * mag;
            meas.push(
                (Matrix3::identity() + d) * b + bias + Vector3::from_fn(|_, _| g.sample(&mut rng)),
            );
            refs.push(mag);
        }
        (meas, refs)
    }

    #[test]
    fn recovers_the_seed_bias_with_honest_sigma() {
        let bias = Vector3::new(4980.0, -560.0, -4710.0);
        let (meas, refs) = data(bias, Matrix3::zeros(), 300.0);
        let c = calibrate(&meas, &refs, false).unwrap();
        for i in 0..3 {
            assert!(
                (c.bias_nt[i] - bias[i]).abs() < 4.0 * c.bias_sigma_nt[i],
                "{} vs {} ± {}",
                c.bias_nt[i],
                bias[i],
                c.bias_sigma_nt[i]
            );
            assert!(c.bias_sigma_nt[i] < 30.0);
        }
        assert!((c.residual_rms_nt - 300.0).abs() < 30.0);
    }

    #[test]
    fn full_calibration_recovers_scale_factors() {
        let bias = Vector3::new(1000.0, 200.0, -700.0);
        let d = Matrix3::new(
            0.01, 0.002, -0.001, 0.002, -0.008, 0.003, -0.001, 0.003, 0.005,
        );
        let (meas, refs) = data(bias, d, 50.0);
        let c = calibrate(&meas, &refs, true).unwrap();
        assert!((c.scale - d).amax() < 1e-3, "{}", c.scale);
        assert!((c.bias_nt - bias).amax() < 30.0, "{}", c.bias_nt);
    }

    #[test]
    fn constant_direction_is_not_observable() {
        let meas = vec![Vector3::new(1e4, 2e4, 3e4); 100];
        let refs = vec![3.7e4; 100];
        assert!(matches!(
            calibrate(&meas, &refs, false),
            Err(Error::NotObservable { .. })
        ));
    }
}
