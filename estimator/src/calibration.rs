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
pub mod multi_pass;
pub use multi_pass::{calibrate_passes, MultiPass, PassPairs};

use crate::error::{Error, Result};
use crate::least_squares::{covariance, not_converged, solve, Normal, Problem, Settings};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, LU, U3};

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
    /// `C` of the torquers' field `C·m` [nT per A·m²], when dipoles were given.
    pub coupling: Option<Matrix3<f64>>,
    /// Full parameter covariance (bias, then D's elements, then C row by row).
    pub covariance: DMatrix<f64>,
    /// RMS of `|B_meas − ΔB| − |B_IGRF|` over the readings kept [nT].
    pub residual_rms_nt: f64,
    pub iterations: usize,
    pub samples: usize,
    /// Readings rejected as outliers (indices into the input).
    pub outliers: Vec<usize>,
}

/// Rejection threshold of the scalar residual, in robust σ (1.4826·MAD).
pub const OUTLIER_SIGMA: f64 = 5.0;
/// Readings needed by the bias-only and the full (bias, scale, non-orthogonality) fit, and
/// the extra ones the torquer coupling needs.
const MIN_SAMPLES_BIAS: usize = 10;
const MIN_SAMPLES_FULL: usize = 30;
const EXTRA_SAMPLES_COUPLING: usize = 20;
/// The linear start uses the readings whose magnitude is within this fraction of the model's.
const PLAUSIBLE_MAGNITUDE_FRACTION: f64 = 0.25;
/// The noise the first round's coupling prior is weighed against [nT].
const START_SIGMA_NT: f64 = 1000.0;
/// Rounds of fit and outlier rejection at most.
const REJECTION_ROUNDS: usize = 4;
/// Iteration budget of each round's fit.
const MAX_ITERATIONS: usize = 100;
/// Scale factors with a σ above this are not observable from the pass.
const MAX_SCALE_SIGMA: f64 = 0.1;

struct Scalar<'a> {
    meas: &'a [Vector3<f64>],
    reference: &'a [f64],
    dipole: Option<&'a [Vector3<f64>]>,
    used: &'a [bool],
    full: bool,
    /// Prior weight `(σ_noise/σ_prior)²` of each element of `C`: the scalar residual cannot see
    /// every direction of `C` (with `m ⟂ B`, as the B-cross control law commands, its isotropic
    /// part changes |B| only to second order), so the prior holds what the data leave free.
    coupling_weight: f64,
    /// Positions (in `meas`) from which the bias has stepped; 3 parameters each, last.
    steps: &'a [usize],
}

fn d_of(x: &DVector<f64>, full: bool) -> Matrix3<f64> {
    if !full {
        return Matrix3::zeros();
    }
    Matrix3::new(x[3], x[6], x[7], x[6], x[4], x[8], x[7], x[8], x[5])
}

impl Scalar<'_> {
    fn coupling_at(&self) -> usize {
        if self.full {
            9
        } else {
            3
        }
    }

    fn steps_at(&self) -> usize {
        self.coupling_at() + if self.dipole.is_some() { 9 } else { 0 }
    }

    fn coupling(&self, x: &DVector<f64>) -> Matrix3<f64> {
        let c = self.coupling_at();
        if self.dipole.is_none() {
            return Matrix3::zeros();
        }
        Matrix3::from_fn(|r, j| x[c + 3 * r + j])
    }

    /// What every sample's residual shares at `x`: the LU factors of `I + D` and of its
    /// transpose, and `C` (factored once per parameter vector, not once per sample).
    fn shared(&self, x: &DVector<f64>) -> Shared {
        let m = Matrix3::identity() + d_of(x, self.full);
        let lu_t = m.transpose().lu();
        Shared {
            lu: m.lu(),
            transpose_invertible: lu_t.is_invertible(),
            lu_t,
            coupling: self.coupling(x),
        }
    }

    /// The residual alone (what [`Scalar::residual_with`] gives with its gradient), `None`
    /// where `I + D` is singular.
    fn residual_only(&self, sh: &Shared, x: &DVector<f64>, k: usize) -> Option<f64> {
        let c = self.corrected(sh, x, k)?;
        // The gradient's solve with the transpose fails exactly when its factor is singular.
        sh.transpose_invertible
            .then(|| c.norm() - self.reference[k])
    }

    /// The corrected field `(I + D)⁻¹(B − b − C·m)` of sample k.
    fn corrected(&self, sh: &Shared, x: &DVector<f64>, k: usize) -> Option<Vector3<f64>> {
        let st = self.steps_at();
        let mut b = Vector3::new(x[0], x[1], x[2]);
        for (j, at) in self.steps.iter().enumerate() {
            if k >= *at {
                b += Vector3::new(x[st + 3 * j], x[st + 3 * j + 1], x[st + 3 * j + 2]);
            }
        }
        let dip = self.dipole.map_or(Vector3::zeros(), |d| d[k]);
        let y = self.meas[k] - b - sh.coupling * dip;
        sh.lu.solve(&y)
    }

    /// Residual and its gradient for sample k: `r = |(I + D)⁻¹(B − b − C·m)| − R`.
    fn residual_with(&self, sh: &Shared, x: &DVector<f64>, k: usize) -> Option<(f64, [f64; 24])> {
        let st = self.steps_at();
        let dip = self.dipole.map_or(Vector3::zeros(), |d| d[k]);
        let c = self.corrected(sh, x, k)?; // corrected field
        let n = c.norm();
        let r = n - self.reference[k];
        let u = c / n;
        // ∂r/∂b = −uᵀ(I+D)⁻¹; ∂r/∂D_ij = −uᵀ(I+D)⁻¹ E_ij c; ∂r/∂C_ij = −[(I+D)⁻ᵀu]_i m_j.
        let w = sh.lu_t.solve(&u)?; // (I+D)⁻ᵀ·u
        let mut g = [0.0; 24];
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
        if self.dipole.is_some() {
            let at = self.coupling_at();
            for i in 0..3 {
                for j in 0..3 {
                    g[at + 3 * i + j] = -w[i] * dip[j];
                }
            }
        }
        for (j, at) in self.steps.iter().enumerate() {
            if k >= *at {
                g[st + 3 * j] = -w.x;
                g[st + 3 * j + 1] = -w.y;
                g[st + 3 * j + 2] = -w.z;
            }
        }
        Some((r, g))
    }
}

/// The part of the residuals that depends on the parameters only ([`Scalar::shared`]).
struct Shared {
    lu: LU<f64, U3, U3>,
    lu_t: LU<f64, U3, U3>,
    transpose_invertible: bool,
    coupling: Matrix3<f64>,
}

impl Problem for Scalar<'_> {
    fn linearize(&mut self, x: &DVector<f64>) -> Result<Normal> {
        let n = x.len();
        let mut jtj = DMatrix::zeros(n, n);
        let mut jtr = DVector::zeros(n);
        let mut cost = 0.0;
        let mut residuals = 0;
        let sh = self.shared(x);
        for k in (0..self.meas.len()).filter(|k| self.used[*k]) {
            let (r, g) = self.residual_with(&sh, x, k).ok_or(Error::NotObservable {
                what: "scale factors",
                reason: "I + D became singular".into(),
            })?;
            cost += r * r;
            residuals += 1;
            for i in 0..n {
                jtr[i] += g[i] * r;
                for j in 0..n {
                    jtj[(i, j)] += g[i] * g[j];
                }
            }
        }
        if self.dipole.is_some() {
            for i in self.coupling_at()..self.steps_at() {
                jtj[(i, i)] += self.coupling_weight;
                jtr[i] += self.coupling_weight * x[i];
                cost += self.coupling_weight * x[i] * x[i];
            }
        }
        Ok(Normal {
            cost,
            jtj,
            jtr,
            residuals,
        })
    }

    fn cost(&mut self, x: &DVector<f64>) -> Result<f64> {
        let prior: f64 = if self.dipole.is_some() {
            (self.coupling_at()..self.steps_at())
                .map(|i| self.coupling_weight * x[i] * x[i])
                .sum()
        } else {
            0.0
        };
        let sh = self.shared(x);
        Ok((0..self.meas.len())
            .filter(|k| self.used[*k])
            .map(|k| {
                self.residual_only(&sh, x, k)
                    .map_or(f64::INFINITY, |r| r * r)
            })
            .sum::<f64>()
            + prior)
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

/// The iteration's start: centred TWOSTEP ([`twostep_centered`]) over the readings whose
/// magnitude is within 25 % of the model's, when at least `needed` are; over all of them
/// otherwise. Spikes of tens of µT would throw the linear estimate by thousands of nT; the
/// rejection loop decides about the rest.
fn linear_start(
    meas_nt: &[Vector3<f64>],
    reference_nt: &[f64],
    needed: usize,
) -> Result<Vector3<f64>> {
    let (m0, r0): (Vec<Vector3<f64>>, Vec<f64>) = meas_nt
        .iter()
        .zip(reference_nt)
        .filter(|(m, r)| (m.norm() / **r - 1.0).abs() < PLAUSIBLE_MAGNITUDE_FRACTION)
        .map(|(m, r)| (*m, *r))
        .unzip();
    if m0.len() >= needed {
        twostep_centered(&m0, &r0)
    } else {
        twostep_centered(meas_nt, reference_nt)
    }
}

/// Scalar calibration from paired measured vectors and model magnitudes [nT]. With `full`, also
/// estimates the symmetric `D`; it is refused as not observable when its information matrix is
/// singular or its σ exceeds 10 %.
pub fn calibrate(
    meas_nt: &[Vector3<f64>],
    reference_nt: &[f64],
    full: bool,
) -> Result<Calibration> {
    calibrate_robust(meas_nt, reference_nt, None, &[], full)
}

/// Readings a fit needs: [`MIN_SAMPLES_FULL`] with `D` (else [`MIN_SAMPLES_BIAS`]), plus
/// [`EXTRA_SAMPLES_COUPLING`] with the coupling.
fn samples_needed(full: bool, coupling: bool) -> usize {
    let base = if full {
        MIN_SAMPLES_FULL
    } else {
        MIN_SAMPLES_BIAS
    };
    base + if coupling { EXTRA_SAMPLES_COUPLING } else { 0 }
}

/// The residual of every reading at `x` (∞ where it has none) and the robust σ of those in
/// `used`: `1.4826·median |r|` (the MAD about zero, σ of a normal distribution).
fn residuals_and_sigma(problem: &Scalar, x: &DVector<f64>, used: &[bool]) -> (Vec<f64>, f64) {
    let shared = problem.shared(x);
    let res: Vec<f64> = (0..problem.meas.len())
        .map(|k| {
            problem
                .residual_only(&shared, x, k)
                .unwrap_or(f64::INFINITY)
        })
        .collect();
    let mut abs: Vec<f64> = res
        .iter()
        .zip(used)
        .filter(|(_, u)| **u)
        .map(|(r, _)| r.abs())
        .collect();
    abs.sort_by(f64::total_cmp);
    let robust_sigma = 1.4826 * abs[abs.len() / 2];
    (res, robust_sigma)
}

/// Scalar calibration that also estimates the torquers' coupling `C` when the dipole during
/// each reading is given, and rejects outliers: after each fit, readings whose residual is
/// beyond [`OUTLIER_SIGMA`] robust σ (1.4826·MAD of the residuals) are dropped and the fit is
/// repeated, until the set no longer changes (at most four rounds). Spikes of tens of µT
/// would otherwise pull the bias by hundreds of nT.
pub fn calibrate_robust(
    meas_nt: &[Vector3<f64>],
    reference_nt: &[f64],
    dipole_am2: Option<&[Vector3<f64>]>,
    bias_steps_at: &[usize],
    full: bool,
) -> Result<Calibration> {
    // At most two steps fit the gradient's fixed size; more are left to the batch.
    let steps = &bias_steps_at[..bias_steps_at.len().min(2)];
    let needed = samples_needed(full, dipole_am2.is_some());
    if meas_nt.len() < needed {
        return Err(Error::TooFewSamples {
            usable: meas_nt.len(),
            total: meas_nt.len(),
            needed,
        });
    }
    let mut used = vec![true; meas_nt.len()];
    let b0 = linear_start(meas_nt, reference_nt, needed)?;
    let n_params =
        3 + if full { 6 } else { 0 } + if dipole_am2.is_some() { 9 } else { 0 } + 3 * steps.len();
    let mut x = DVector::zeros(n_params);
    x[0] = b0.x;
    x[1] = b0.y;
    x[2] = b0.z;
    let mut sol = None;
    let mut sigma_nt: f64 = START_SIGMA_NT;
    let weight = |sigma_nt: f64| (sigma_nt / crate::priors::COUPLING_PRIOR_NT_PER_AM2).powi(2);
    for _round in 0..REJECTION_ROUNDS {
        let mut problem = Scalar {
            meas: meas_nt,
            reference: reference_nt,
            dipole: dipole_am2,
            used: &used,
            full,
            coupling_weight: weight(sigma_nt),
            steps,
        };
        let s = solve(
            &mut problem,
            x.clone(),
            &Settings {
                max_iterations: MAX_ITERATIONS,
                ..Settings::default()
            },
        )?;
        x = s.x.clone();
        let (res, robust_sigma) = residuals_and_sigma(&problem, &x, &used);
        sigma_nt = robust_sigma.max(1.0);
        let next: Vec<bool> = res
            .iter()
            .map(|r| r.abs() <= OUTLIER_SIGMA * robust_sigma)
            .collect();
        sol = Some(s);
        if next == used || next.iter().filter(|u| **u).count() < needed {
            break;
        }
        used = next;
    }
    let sol = sol.expect("at least one round");
    let dof = (sol.normal.residuals as f64 - sol.x.len() as f64).max(1.0);
    let sigma2 = sol.normal.cost / dof;
    let rms = (sol.normal.cost / sol.normal.residuals.max(1) as f64).sqrt();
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
        if s.iter().any(|v| *v > MAX_SCALE_SIGMA) {
            return Err(Error::NotObservable {
                what: "scale factors",
                reason: format!(
                    "σ up to {:.3} (> {MAX_SCALE_SIGMA})",
                    s.iter().cloned().fold(0.0, f64::max)
                ),
            });
        }
    }
    let problem = Scalar {
        meas: meas_nt,
        reference: reference_nt,
        dipole: dipole_am2,
        used: &used,
        full,
        coupling_weight: weight(sigma_nt),
        steps,
    };
    Ok(Calibration {
        bias_nt: Vector3::new(sol.x[0], sol.x[1], sol.x[2]),
        bias_sigma_nt: Vector3::new(sd(0), sd(1), sd(2)),
        scale: d_of(&sol.x, full),
        scale_sigma,
        coupling: dipole_am2.map(|_| problem.coupling(&sol.x)),
        covariance: cov,
        residual_rms_nt: rms,
        iterations: sol.iterations,
        samples: sol.normal.residuals,
        outliers: (0..used.len()).filter(|k| !used[*k]).collect(),
    })
}

/// The bias covariance [nT²] that an unestimated residual scale `D` adds to a bias-only
/// calibration at `bias_nt`, `D`'s three diagonal elements (scale) of a priori 1σ
/// `sigma_d[0]` and its three off-diagonal ones (non-orthogonality) of `sigma_d[1]`
/// (dimensionless): the consider covariance `S·Σ_D·Sᵀ`, `S = (H_bᵀ·H_b)⁻¹·H_bᵀ·H_D` the
/// sensitivity of the least-squares bias to `D`, with `H_b` and `H_D` the partials of
/// `|B_meas − ΔB| − |B_IGRF|` with respect to `ΔB` (`−uᵀ`) and to `D` at `D = 0` (`−uᵀ·E_ij·c`,
/// `c = B_meas − ΔB`, `u = c/|c|`), over the readings `used` (Tapley, Schutz & Born,
/// *Statistical Orbit Determination*, ch. 6, consider covariance analysis). `None` where the
/// readings do not determine the bias.
pub fn scale_consider_covariance(
    meas_nt: &[Vector3<f64>],
    used: &[bool],
    bias_nt: &Vector3<f64>,
    sigma_d: [f64; 2],
) -> Option<Matrix3<f64>> {
    let mut hb_hb = Matrix3::<f64>::zeros();
    let mut hb_hd = nalgebra::Matrix3x6::<f64>::zeros();
    for (m, _) in meas_nt.iter().zip(used).filter(|(_, u)| **u) {
        let c = m - bias_nt;
        let u = c.normalize();
        let hd = nalgebra::RowVector6::new(
            u.x * c.x,
            u.y * c.y,
            u.z * c.z,
            u.x * c.y + u.y * c.x,
            u.x * c.z + u.z * c.x,
            u.y * c.z + u.z * c.y,
        );
        hb_hb += u * u.transpose();
        hb_hd += u * hd;
    }
    let s = hb_hb.cholesky()?.solve(&hb_hd);
    let sd = nalgebra::Vector6::from_fn(|i, _| sigma_d[i / 3]);
    let s = s * nalgebra::Matrix6::from_diagonal(&sd);
    Some(s * s.transpose())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal as Gauss};

    fn assert_bias_within_4_sigma(c: &Calibration, bias: &Vector3<f64>) {
        for i in 0..3 {
            assert!(
                (c.bias_nt[i] - bias[i]).abs() < 4.0 * c.bias_sigma_nt[i],
                "axis {i}: {} vs {} ± {}",
                c.bias_nt[i],
                bias[i],
                c.bias_sigma_nt[i]
            );
        }
    }

    /// The residual's gradient and the normal equations against central finite differences of
    /// the residual alone (`residual_only`, no gradient code), with every parameter block in
    /// play: bias, `D`, `C`, two bias steps, a reading left out and the coupling prior.
    #[test]
    fn the_scalar_gradient_and_normal_equations_match_finite_differences() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(29);
        let u = |b: f64| rand_distr::Uniform::new(-b, b).unwrap();
        let n = 40;
        let meas: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::from_fn(|_, _| u(40_000.0).sample(&mut rng)))
            .collect();
        let refs: Vec<f64> = meas.iter().map(|m| m.norm() * 0.97).collect();
        let dip: Vec<Vector3<f64>> = (0..n)
            .map(|_| Vector3::from_fn(|_, _| u(0.2).sample(&mut rng)))
            .collect();
        let mut used = vec![true; n];
        used[5] = false;
        let steps = [12usize, 28];
        let mut p = Scalar {
            meas: &meas,
            reference: &refs,
            dipole: Some(&dip),
            used: &used,
            full: true,
            coupling_weight: 0.5,
            steps: &steps,
        };
        // bias, D (6), C (9), the two steps (3 each).
        let typical = |i: usize| match i {
            0..=2 | 18..=23 => 1000.0,
            3..=8 => 0.02,
            _ => 2000.0,
        };
        let x = DVector::from_fn(24, |i, _| u(typical(i)).sample(&mut rng));
        let r_at = |x: &DVector<f64>, k: usize| {
            let sh = p.shared(x);
            p.residual_only(&sh, x, k).unwrap()
        };
        let fd = |k: usize, i: usize| {
            let h = 1e-4 * typical(i);
            let (mut a, mut b) = (x.clone(), x.clone());
            a[i] += h;
            b[i] -= h;
            (r_at(&a, k) - r_at(&b, k)) / (2.0 * h)
        };
        let sh = p.shared(&x);
        let mut jtj = DMatrix::<f64>::zeros(24, 24);
        let mut jtr = DVector::<f64>::zeros(24);
        let mut cost = 0.0;
        for (k, in_use) in used.iter().enumerate() {
            let (r, g) = p.residual_with(&sh, &x, k).unwrap();
            assert!((r - r_at(&x, k)).abs() < 1e-9, "sample {k}: residual");
            let d = DVector::from_fn(24, |i, _| fd(k, i));
            for i in 0..24 {
                assert!(
                    (g[i] - d[i]).abs() < 1e-6 * d[i].abs().max(1e-3 / typical(i)),
                    "sample {k}, parameter {i}: {} vs {}",
                    g[i],
                    d[i]
                );
            }
            if *in_use {
                jtj += &d * d.transpose();
                jtr += &d * r;
                cost += r * r;
            }
        }
        for i in 9..18 {
            jtj[(i, i)] += 0.5;
            jtr[i] += 0.5 * x[i];
            cost += 0.5 * x[i] * x[i];
        }
        let normal = p.linearize(&x).unwrap();
        assert_eq!(normal.residuals, n - 1);
        assert!((normal.cost - cost).abs() < 1e-9 * cost);
        assert!((p.cost(&x).unwrap() - cost).abs() < 1e-9 * cost);
        // Entry by entry, each on its own scale (Cauchy–Schwarz: |JᵀJᵢⱼ| ≤ √(JᵀJᵢᵢ·JᵀJⱼⱼ),
        // |Jᵀrᵢ| ≤ √(JᵀJᵢᵢ·cost)): against the matrix's largest entry, the prior's 0.5 on the
        // coupling's diagonal would hide under the scale factors' 10¹⁰.
        for i in 0..24 {
            let tol = 1e-5 * (jtj[(i, i)] * cost).sqrt();
            assert!(
                (normal.jtr[i] - jtr[i]).abs() < tol,
                "Jᵀr[{i}]: {} vs {}",
                normal.jtr[i],
                jtr[i]
            );
            for j in 0..24 {
                let tol = 1e-5 * (jtj[(i, i)] * jtj[(j, j)]).sqrt();
                assert!(
                    (normal.jtj[(i, j)] - jtj[(i, j)]).abs() < tol,
                    "JᵀJ[{i}, {j}]: {} vs {}",
                    normal.jtj[(i, j)],
                    jtj[(i, j)]
                );
            }
        }
    }

    /// A beacon pass's geometry: 15 field directions 30 s apart on a slow tumble, and their
    /// magnitudes [nT].
    fn beacon_like_pass() -> (Vec<Vector3<f64>>, Vec<f64>) {
        let dirs = (0..15)
            .map(|k| {
                let t = k as f64 * 30.0;
                Vector3::new(
                    (0.09 * t).cos() * (0.031 * t + 0.4).sin(),
                    (0.09 * t).sin() * (0.031 * t + 0.4).sin(),
                    (0.031 * t + 0.4).cos(),
                )
            })
            .collect();
        let refs = (0..15).map(|k| 38_000.0 + 300.0 * k as f64).collect();
        (dirs, refs)
    }

    /// The consider covariance against what it predicts: 400 beacon-like passes (15 noiseless
    /// readings) whose magnetometer has a random scale (uniform ±1 %) and non-orthogonality
    /// (±0.5 %), each fitted by the nonlinear bias-only calibration; the scatter of the biases
    /// found must match `S·Σ_D·Sᵀ` (per axis within 15 %, the sampling error of a variance from
    /// 400 draws being 7 %).
    #[test]
    fn the_scale_consider_covariance_is_the_scatter_an_unestimated_scale_puts_in_the_bias() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let bias = Vector3::new(800.0, -1500.0, 300.0);
        let (dirs, refs) = beacon_like_pass();
        let clean: Vec<Vector3<f64>> = dirs.iter().zip(&refs).map(|(d, r)| d * *r + bias).collect();
        let used = vec![true; 15];
        let bounds = [0.01, 0.005];
        let sigma = bounds.map(|b| b / 3f64.sqrt());
        let predicted = scale_consider_covariance(&clean, &used, &bias, sigma).unwrap();
        let u = |b: f64| rand_distr::Uniform::new(-b, b).unwrap();
        let mut sum = Matrix3::zeros();
        let draws = 400;
        for _ in 0..draws {
            let mut d = Matrix3::zeros();
            for i in 0..3 {
                d[(i, i)] = u(bounds[0]).sample(&mut rng);
            }
            for (r, c) in [(0, 1), (0, 2), (1, 2)] {
                let v = u(bounds[1]).sample(&mut rng);
                d[(r, c)] = v;
                d[(c, r)] = v;
            }
            let meas: Vec<Vector3<f64>> = dirs
                .iter()
                .zip(&refs)
                .map(|(dir, r)| (Matrix3::identity() + d) * (dir * *r) + bias)
                .collect();
            let e = calibrate(&meas, &refs, false).unwrap().bias_nt - bias;
            sum += e * e.transpose();
        }
        let found = sum / draws as f64;
        for i in 0..3 {
            let ratio = (found[(i, i)] / predicted[(i, i)]).sqrt();
            assert!(
                (0.85..1.15).contains(&ratio),
                "axis {i}: scatter {:.0} nT, predicted {:.0} nT",
                found[(i, i)].sqrt(),
                predicted[(i, i)].sqrt()
            );
        }
        // Zero where the scale is known exactly.
        let none = scale_consider_covariance(&clean, &used, &bias, [0.0, 0.0]).unwrap();
        assert!(none.abs().max() < 1e-9);
    }

    /// The consider covariance, element by element, against the sensitivities of the nonlinear
    /// bias-only fit itself: each of `D`'s six elements moved by ±10⁻³ alone (an off-diagonal
    /// one on both sides), the bias refitted, `s_j = Δb/Δd_j` by central differences; then
    /// `S·Σ_D·Sᵀ` must be `σ²·Σ s_j·s_jᵀ` over the scale elements, and over the
    /// non-orthogonal ones, each alone (the scatter test above cannot see one element's share).
    #[test]
    fn the_scale_consider_covariance_is_the_fits_own_sensitivity_to_each_element() {
        let bias = Vector3::new(800.0, -1500.0, 300.0);
        let (dirs, refs) = beacon_like_pass();
        let fit = |d: &Matrix3<f64>| {
            let meas: Vec<Vector3<f64>> = dirs
                .iter()
                .zip(&refs)
                .map(|(dir, r)| (Matrix3::identity() + d) * (dir * *r) + bias)
                .collect();
            calibrate(&meas, &refs, false).unwrap().bias_nt
        };
        let elements = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
        let step = 1e-3;
        let s: Vec<Vector3<f64>> = elements
            .iter()
            .map(|&(r, c)| {
                let mut e = Matrix3::zeros();
                e[(r, c)] = step;
                e[(c, r)] = step;
                (fit(&e) - fit(&-e)) / (2.0 * step)
            })
            .collect();
        let clean: Vec<Vector3<f64>> = dirs.iter().zip(&refs).map(|(d, r)| d * *r + bias).collect();
        let used = vec![true; 15];
        for (sigma, of) in [([0.004, 0.0], 0..3), ([0.0, 0.002], 3..6)] {
            let got = scale_consider_covariance(&clean, &used, &bias, sigma).unwrap();
            let sd = if of.start == 0 { sigma[0] } else { sigma[1] };
            let want: Matrix3<f64> = s[of].iter().map(|v| v * v.transpose() * sd * sd).sum();
            for i in 0..3 {
                for j in 0..3 {
                    let scale = (want[(i, i)] * want[(j, j)]).sqrt();
                    assert!(
                        (got[(i, j)] - want[(i, j)]).abs() < 1e-3 * scale,
                        "σ_D {sigma:?}, [{i}, {j}]: {} vs {} nT²",
                        got[(i, j)],
                        want[(i, j)]
                    );
                }
            }
        }
    }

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
        // 5 robust σ: a clean pass of 3600 Gaussian readings loses none (p ≈ 0.2 %).
        assert!(c.outliers.is_empty(), "{:?}", c.outliers);
        assert_bias_within_4_sigma(&c, &bias);
        for i in 0..3 {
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

    /// The reported σ is honest on a short pass, where the degrees of freedom matter: the noise
    /// variance is estimated from the residuals with ν = n − p = 12 − 3 = 9 degrees of freedom,
    /// so error/σ follows Student's t with 9 and the mean of its square over 400 noise draws
    /// is ν/(ν − 2) = 9/7 within the sampling spread (±0.12 here); n + p or n / p would give
    /// 2.1 or 0.57.
    #[test]
    fn sigma_is_honest_on_a_short_pass() {
        let bias = Vector3::new(4980.0, -560.0, -4710.0);
        let (clean, refs) = data(bias, Matrix3::zeros(), 0.0);
        let (clean, refs): (Vec<_>, Vec<_>) =
            clean.into_iter().zip(refs).step_by(300).take(12).unzip();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let g = Gauss::new(0.0, 100.0).unwrap();
        let (mut sum, mut count) = (0.0, 0);
        for _ in 0..400 {
            let meas: Vec<Vector3<f64>> = clean
                .iter()
                .map(|m| m + Vector3::from_fn(|_, _| g.sample(&mut rng)))
                .collect();
            let c = calibrate(&meas, &refs, false).unwrap();
            for i in 0..3 {
                sum += ((c.bias_nt[i] - bias[i]) / c.bias_sigma_nt[i]).powi(2);
                count += 1;
            }
        }
        let nees = sum / count as f64;
        let nu = 9.0;
        let want = nu / (nu - 2.0);
        assert!(
            (nees - want).abs() < 0.12,
            "mean (error/σ)² = {nees}, Student's t: {want}"
        );
    }

    /// The centred TWOSTEP start is exact on noise-free readings: `z_k − z̄ = 2·(B_k − B̄)ᵀ·b`
    /// holds without error there (Alonso & Shuster 2002, eq. 5–9), so the linear solve returns
    /// the bias itself, not only a start the iteration would repair.
    #[test]
    fn twostep_is_exact_without_noise() {
        let bias = Vector3::new(4980.0, -560.0, -4710.0);
        let (meas, refs) = data(bias, Matrix3::zeros(), 0.0);
        let b = twostep_centered(&meas, &refs).unwrap();
        assert!((b - bias).amax() < 1e-6, "{b} vs {bias}");
        let half = meas.len() / 2;
        let b = twostep_centered(&meas[..half], &refs[..half]).unwrap();
        assert!((b - bias).amax() < 1e-6, "half the pass: {b} vs {bias}");
    }

    /// The start leaves the spikes out: with 2 % of the readings 78 µT off, TWOSTEP over all
    /// of them lands thousands of nT away, over the plausible ones within tens of nT of the
    /// bias; when too few are plausible, all are used.
    /// The plausibility window is open: a reading exactly 25 % above its model's magnitude is
    /// left out of the start (`< 0.25`, not `≤`). Here it is the one reading that does not fit,
    /// so the start is exact without it and off with it.
    #[test]
    fn a_reading_exactly_a_quarter_off_is_left_out_of_the_start() {
        let bias = Vector3::new(4980.0, -560.0, -4710.0);
        let (mut meas, mut refs) = data(bias, Matrix3::zeros(), 0.0);
        meas.truncate(200);
        refs.truncate(200);
        // |m| / r − 1 is exactly 0.25 in floating point: 50 000 / 40 000.
        meas.push(Vector3::new(50_000.0, 0.0, 0.0));
        refs.push(40_000.0);
        assert_eq!(meas[200].norm() / refs[200] - 1.0, 0.25);
        let start = linear_start(&meas, &refs, MIN_SAMPLES_BIAS).unwrap();
        assert!((start - bias).amax() < 1e-6, "{start} vs {bias}");
        let with_it = twostep_centered(&meas, &refs).unwrap();
        assert!(
            (with_it - bias).amax() > 1.0,
            "the reading moves the start: {with_it}"
        );
    }

    #[test]
    fn the_linear_start_leaves_spikes_out() {
        let bias = Vector3::new(4980.0, -560.0, -4710.0);
        let (mut meas, refs) = data(bias, Matrix3::zeros(), 0.0);
        for k in (0..meas.len()).step_by(50) {
            meas[k] += Vector3::new(60_000.0, -40_000.0, 30_000.0);
        }
        let all = twostep_centered(&meas, &refs).unwrap();
        assert!(
            (all - bias).amax() > 1000.0,
            "spikes throw the plain start: {all}"
        );
        // A spike that happens to leave |B| plausible stays in: tens of nT, not thousands.
        let start = linear_start(&meas, &refs, MIN_SAMPLES_BIAS).unwrap();
        assert!((start - bias).amax() < 50.0, "{start} vs {bias}");
        // More needed than plausible readings: all of them, as the plain start.
        let start = linear_start(&meas, &refs, meas.len()).unwrap();
        assert_eq!(start, all);
    }

    /// Each fit refuses a pass with fewer readings than it needs (10 for the bias, 30 with the
    /// scale, 20 more with the coupling), saying how many, and takes one with exactly that.
    #[test]
    fn too_few_readings_are_refused_naming_how_many() {
        let (meas, refs) = data(Vector3::new(900.0, -300.0, 500.0), Matrix3::zeros(), 10.0);
        let dipole: Vec<Vector3<f64>> = (0..meas.len())
            .map(|k| Vector3::new((0.1 * k as f64).sin(), (0.07 * k as f64).cos(), 0.3) * 0.1)
            .collect();
        for (full, coupled, needed) in [
            (false, false, 10),
            (true, false, 30),
            (false, true, 30),
            (true, true, 50),
        ] {
            let d = coupled.then_some(&dipole[..needed - 1]);
            match calibrate_robust(&meas[..needed - 1], &refs[..needed - 1], d, &[], full) {
                Err(Error::TooFewSamples {
                    usable, needed: n, ..
                }) => {
                    assert_eq!(
                        (usable, n),
                        (needed - 1, needed),
                        "full {full}, coupled {coupled}"
                    );
                }
                other => panic!("full {full}, coupled {coupled}: {other:?}"),
            }
            let d = coupled.then_some(&dipole[..needed]);
            let r = calibrate_robust(&meas[..needed], &refs[..needed], d, &[], full);
            assert!(
                !matches!(r, Err(Error::TooFewSamples { .. })),
                "full {full}, coupled {coupled}: {needed} readings are enough: {r:?}"
            );
        }
    }

    /// Rejection never leaves a fit with fewer readings than it needs: on a pass of exactly
    /// that many (30 for the full fit), a spike stays in (and shows in the residual) rather
    /// than leaving 29; with one to spare it is set aside.
    #[test]
    fn rejection_never_leaves_too_few_readings() {
        let bias = Vector3::new(900.0, -300.0, 500.0);
        let (meas, refs) = data(bias, Matrix3::zeros(), 10.0);
        // Readings a minute apart (the full fit's nine parameters need the spread).
        let (mut meas, refs): (Vec<_>, Vec<_>) =
            meas.into_iter().zip(refs).step_by(60).take(31).unzip();
        meas[3].y += 20_000.0;
        let n = MIN_SAMPLES_FULL;
        // With a reading to spare, the spike is set aside ...
        let c = calibrate_robust(&meas[..n + 1], &refs[..n + 1], None, &[], true).unwrap();
        assert_eq!(c.outliers, [3]);
        // ... with none to spare it stays in.
        let c = calibrate_robust(&meas[..n], &refs[..n], None, &[], true).unwrap();
        assert!(c.outliers.is_empty(), "{:?}", c.outliers);
        assert_eq!(c.samples, n);
    }

    /// The torquers' field `C·m` and spikes, as `calibrate_robust` meets them on a controlled
    /// pass: `C` comes back within 4σ element by element (dipoles in every direction, so the
    /// scalar residual sees all nine), the spikes are set aside, and the bias is unmoved.
    #[test]
    fn coupling_is_recovered_and_spikes_are_set_aside() {
        let bias = Vector3::new(2000.0, -800.0, 1500.0);
        let c_true = Matrix3::new(
            12_000.0, -3_000.0, 1_500.0, 2_500.0, -9_000.0, 4_000.0, -1_000.0, 6_000.0, 15_000.0,
        );
        let (mut meas, refs) = data(bias, Matrix3::zeros(), 100.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let u = rand_distr::Uniform::new(-0.2, 0.2).unwrap();
        let dipole: Vec<Vector3<f64>> = (0..meas.len())
            .map(|_| Vector3::from_fn(|_, _| u.sample(&mut rng)))
            .collect();
        for (m, d) in meas.iter_mut().zip(&dipole) {
            *m += c_true * d;
        }
        let spikes = [100, 1000, 2000, 3000];
        for k in spikes {
            meas[k].x += 30_000.0;
        }
        let c = calibrate_robust(&meas, &refs, Some(&dipole), &[], false).unwrap();
        assert_eq!(c.outliers, spikes, "the spikes and nothing else");
        let got = c.coupling.expect("C estimated");
        for r in 0..3 {
            for j in 0..3 {
                let sigma = c.covariance[(3 + 3 * r + j, 3 + 3 * r + j)].sqrt();
                assert!(
                    (got[(r, j)] - c_true[(r, j)]).abs() < 4.0 * sigma,
                    "C[{r}{j}] = {} vs {} ± {sigma}",
                    got[(r, j)],
                    c_true[(r, j)]
                );
            }
        }
        assert_bias_within_4_sigma(&c, &bias);
        assert!(
            (c.residual_rms_nt - 100.0).abs() < 15.0,
            "{}",
            c.residual_rms_nt
        );
    }

    /// A pass whose field stays near one plane (a spin about one axis, tilting ±0.02 rad) fixes
    /// the bias but not the six elements of `D`: the full fit refuses them as not observable
    /// (σ 0.47, above 0.1), and the bias-only fit on the same readings is taken.
    #[test]
    fn scale_factors_a_narrow_pass_cannot_see_are_refused() {
        let bias = Vector3::new(1000.0, 200.0, -700.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let g = Gauss::new(0.0, 50.0).unwrap();
        let (mut meas, mut refs) = (Vec::new(), Vec::new());
        for k in 0..600 {
            let t = k as f64;
            let mag = 40_000.0 + 5_000.0 * (t / 300.0).sin();
            let tilt = 0.02 * (t / 50.0).sin();
            let dir = Vector3::new((0.03 * t).cos(), (0.03 * t).sin(), tilt).normalize();
            meas.push(dir * mag + bias + Vector3::from_fn(|_, _| g.sample(&mut rng)));
            refs.push(mag);
        }
        let (meas, refs) = (&meas[..], &refs[..]);
        match calibrate(meas, refs, true) {
            Err(Error::NotObservable { what, reason }) => {
                assert_eq!(what, "scale factors", "{reason}");
            }
            other => panic!("{other:?}"),
        }
        assert!(calibrate(meas, refs, false).is_ok());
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
