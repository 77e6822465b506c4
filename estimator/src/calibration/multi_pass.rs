//! The magnetometer bias from many passes: the scalar calibration of [`super`] over the pooled
//! readings of a span of passes (a day or a week of beacons, from every station), which a
//! single 15-sample beacon pass gives only to about ±150 nT.
//!
//! **Model.** Every reading `k` of every pass `p` kept obeys the scalar calibration
//!
//! `|B_meas,pk − ΔB|² ≈ |B_IGRF,pk|²`, i.e. the residual `r_pk = |B_meas,pk − ΔB| − |B_IGRF,pk|`
//!
//! with one bias `ΔB` [nT] in body axes common to all passes (and, where observable, the
//! symmetric `D` of `B_meas = (I + D)·B + ΔB`). The start is the centred TWOSTEP estimate over
//! the pooled readings and the fit is Gauss–Newton/LM on the exact residual, with the existing
//! rejection of single readings beyond [`super::OUTLIER_SIGMA`] robust σ ([`calibrate_robust`];
//! Alonso & Shuster, *TWOSTEP: A fast robust algorithm for attitude-independent
//! magnetometer-bias determination*, J. Astronaut. Sci. 50(4), 2002, and *Complete linear
//! attitude-independent magnetometer calibration*, 2002). Its 1σ is the least-squares one,
//! `P = σ̂²·(JᵀJ)⁻¹` with `J_pk = ∂r_pk/∂ΔB = −u_pkᵀ`, `u = (B_meas − ΔB)/|B_meas − ΔB|`, and
//! `σ̂² = Σr²/(n − 3)`: with the noise white and the passes consistent it is the Cramér–Rao
//! bound of all the readings pooled.
//!
//! **Passes set aside.** A pass breaks the common model in two ways, and is set aside for it:
//!
//! - *its readings do not fit* `|B_IGRF|` (a wrong clock puts the orbit and the field model
//!   elsewhere: 76 days off is thousands of nT): its robust residual at the pooled bias,
//!   `s_p = 1.4826·median_k |r_pk|`, exceeds [`RESIDUAL_RATIO`] times the noise of the other
//!   passes (the median of their own fits' residual RMS), and its own fit does not bring it
//!   within that either; a pass whose own fit fits is judged by its bias instead;
//! - *its bias stepped* (an onboard magnetic source switched): its own calibration fits, but its
//!   bias `ΔB_p ± σ_p` disagrees with the pooled one on some axis by more than
//!   [`BIAS_SIGMAS`] combined σ, `|ΔB_p,i − ΔB_i| > 4·√(σ_p,i² + σ_i²)`.
//!
//! After each fit the worst such pass (largest ratio to its threshold) is set aside and the
//! pooled fit repeated, until none is left. A pass is set aside only when at least
//! [`MIN_PASSES_TO_JUDGE`] are in (with two that disagree, which one is wrong is not known: both
//! stay and a warning says so) and the readings left still make the fit; single readings are
//! rejected by the fit itself, which never leaves fewer than it needs.
use super::{calibrate_robust, Calibration};
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::Serialize;

/// A pass's robust residual at the pooled bias beyond this many times the other passes' noise
/// (and its own fit's residual too): its readings do not fit the field model (clock, orbit).
pub const RESIDUAL_RATIO: f64 = 3.0;
/// A pass's own bias farther than this many combined σ from the pooled one on some axis: its
/// bias stepped.
pub const BIAS_SIGMAS: f64 = 4.0;
/// Passes needed in the pool before one may be set aside (a majority to judge by).
pub const MIN_PASSES_TO_JUDGE: usize = 3;
/// Readings the bias-only fit needs (as [`super::calibrate`]'s).
const MIN_READINGS: usize = 10;
/// `D` is applied (its bias reported) where the χ² of its six elements exceeds the 99.9 %
/// point of χ²₆; otherwise it would only add its own noise.
const SCALE_CHI2_999: f64 = 22.458;

/// One pass's calibration pairs (the reconstruction's `Pass::calibration_pairs`): the
/// measured body field and the model field magnitude along the orbit, both [nT].
#[derive(Debug, Clone)]
pub struct PassPairs {
    /// The caller's name for the pass (the service's pass id).
    pub id: i64,
    pub meas_nt: Vec<Vector3<f64>>,
    pub reference_nt: Vec<f64>,
}

/// Why a pass is not in the pooled fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SetAsideReason {
    /// Its readings do not fit `|B_IGRF|` along its orbit (a wrong clock, orbit or model).
    Residual,
    /// Its own bias disagrees with the pooled one (the bias stepped).
    BiasStep,
    /// It has no magnetometer reading.
    NoReadings,
}

/// A pass's own calibration (bias-only), where it has enough readings.
#[derive(Debug, Clone, Serialize)]
pub struct OwnBias {
    #[serde(rename = "mag_bias_nT")]
    pub bias_nt: [f64; 3],
    #[serde(rename = "mag_bias_sigma_nT")]
    pub sigma_nt: [f64; 3],
    #[serde(rename = "residual_rms_nT")]
    pub residual_rms_nt: f64,
}

/// What became of one pass.
#[derive(Debug, Clone, Serialize)]
pub struct PassOutcome {
    pub id: i64,
    /// Readings the pass gave.
    pub readings: usize,
    /// Readings of it in the final pooled fit (0 when set aside).
    pub used: usize,
    /// Its own bias ± σ (None with fewer than 10 readings or where its own fit failed).
    pub own: Option<OwnBias>,
    /// Why its own fit failed, where it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub own_error: Option<String>,
    /// `1.4826·median |r|` of its readings at the pooled bias (the last pool it was in) [nT].
    #[serde(rename = "residual_nT")]
    pub residual_nt: f64,
    /// Largest `|ΔB_p,i − ΔB_i| / √(σ_p,i² + σ_i²)` over the axes (where it has its own bias).
    pub bias_z: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub set_aside: Option<SetAsideReason>,
    /// The numbers behind `set_aside`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
}

/// A single reading the pooled fit rejected (beyond [`super::OUTLIER_SIGMA`] robust σ).
#[derive(Debug, Clone, Serialize)]
pub struct ReadingOutlier {
    pub pass_id: i64,
    /// Index into the pass's calibration pairs.
    pub index: usize,
    #[serde(rename = "residual_nT")]
    pub residual_nt: f64,
}

/// The multi-pass calibration.
#[derive(Debug, Clone)]
pub struct MultiPass {
    /// The pooled bias ΔB [nT] and its 1σ: the full fit's where `D` is significant
    /// (`scale_applied`), the bias-only fit's otherwise.
    pub bias_nt: Vector3<f64>,
    pub bias_sigma_nt: Vector3<f64>,
    /// The bias covariance [nT²].
    pub bias_covariance: Matrix3<f64>,
    /// `D` and the σ of (D11, D22, D33, D12, D13, D23), where the pooled readings observe it.
    pub scale: Option<(Matrix3<f64>, [f64; 6])>,
    /// Whether `D` is significant (χ² of its elements beyond the 99.9 % point) and so applied.
    pub scale_applied: bool,
    /// Why the scale is not given, where it is not.
    pub scale_unobservable: Option<String>,
    /// RMS of the residual over the readings of the final fit [nT].
    pub residual_rms_nt: f64,
    /// Readings in the final fit.
    pub samples: usize,
    /// Every pass, in the input order.
    pub passes: Vec<PassOutcome>,
    /// Single readings of the passes used that the final fit rejected.
    pub readings_set_aside: Vec<ReadingOutlier>,
    /// Pooled fits done (one more than the passes set aside for residual or bias).
    pub rounds: usize,
    /// What the caller should know (passes that disagree but too few to tell which is wrong).
    pub warnings: Vec<String>,
}

/// `|B_meas − ΔB| − |B_IGRF|` per reading.
fn residuals(p: &PassPairs, bias: &Vector3<f64>) -> Vec<f64> {
    p.meas_nt
        .iter()
        .zip(&p.reference_nt)
        .map(|(m, r)| (m - bias).norm() - r)
        .collect()
}

/// `1.4826·median |x|`: the σ of Gaussian residuals, robust to a minority of outliers.
fn robust_sigma(x: &[f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    let mut a: Vec<f64> = x.iter().map(|v| v.abs()).collect();
    a.sort_by(f64::total_cmp);
    let n = a.len();
    let median = if n % 2 == 1 {
        a[n / 2]
    } else {
        0.5 * (a[n / 2 - 1] + a[n / 2])
    };
    1.4826 * median
}

fn median(mut x: Vec<f64>) -> f64 {
    x.sort_by(f64::total_cmp);
    let n = x.len();
    if n % 2 == 1 {
        x[n / 2]
    } else {
        0.5 * (x[n / 2 - 1] + x[n / 2])
    }
}

/// Pooled readings: measured [nT], model magnitudes [nT], and (pass, index) of each.
struct Pool {
    meas: Vec<Vector3<f64>>,
    refs: Vec<f64>,
    from: Vec<(usize, usize)>,
}

/// The pooled readings of the passes `active`, and where each came from (pass, index).
fn pool(passes: &[PassPairs], active: &[bool]) -> Pool {
    let mut meas = Vec::new();
    let mut refs = Vec::new();
    let mut from = Vec::new();
    for (p, pass) in passes.iter().enumerate().filter(|(p, _)| active[*p]) {
        for (k, (m, r)) in pass.meas_nt.iter().zip(&pass.reference_nt).enumerate() {
            meas.push(*m);
            refs.push(*r);
            from.push((p, k));
        }
    }
    Pool { meas, refs, from }
}

/// The χ² of `D`'s six elements against their covariance (block 3..9 of the full fit's).
fn scale_chi2(full: &Calibration) -> Option<f64> {
    let d = full.scale;
    let v = Vector6::new(
        d[(0, 0)],
        d[(1, 1)],
        d[(2, 2)],
        d[(0, 1)],
        d[(0, 2)],
        d[(1, 2)],
    );
    let p = Matrix6::from_fn(|i, j| full.covariance[(3 + i, 3 + j)]);
    let inv = p.try_inverse()?;
    Some((v.transpose() * inv * v)[0])
}

/// The pairs of every pass match, and all together hold at least [`MIN_READINGS`].
fn check_pairs(passes: &[PassPairs]) -> Result<()> {
    for p in passes {
        if p.meas_nt.len() != p.reference_nt.len() {
            return Err(Error::NotObservable {
                what: "magnetometer bias",
                reason: format!(
                    "pass {} has {} readings and {} model magnitudes",
                    p.id,
                    p.meas_nt.len(),
                    p.reference_nt.len()
                ),
            });
        }
    }
    let total: usize = passes.iter().map(|p| p.meas_nt.len()).sum();
    if total < MIN_READINGS {
        return Err(Error::TooFewSamples {
            usable: total,
            total,
            needed: MIN_READINGS,
        });
    }
    Ok(())
}

/// Each pass before the pooling: its own fit (or why it has none), nothing used yet, and set
/// aside where it has no reading.
fn initial_outcomes(
    passes: &[PassPairs],
    own: &[std::result::Result<Calibration, String>],
) -> Vec<PassOutcome> {
    passes
        .iter()
        .zip(own)
        .map(|(p, o)| PassOutcome {
            id: p.id,
            readings: p.meas_nt.len(),
            used: 0,
            own: o.as_ref().ok().map(|c| OwnBias {
                bias_nt: c.bias_nt.into(),
                sigma_nt: c.bias_sigma_nt.into(),
                residual_rms_nt: c.residual_rms_nt,
            }),
            own_error: o.as_ref().err().cloned(),
            residual_nt: f64::NAN,
            bias_z: None,
            set_aside: p.meas_nt.is_empty().then_some(SetAsideReason::NoReadings),
            detail: p
                .meas_nt
                .is_empty()
                .then(|| "no magnetometer reading".to_string()),
        })
        .collect()
}

/// The pass in the pool (`in_pool`) that is furthest beyond its threshold, with the ratio to
/// it, the reason and a detail in numbers: its own bias `z` combined σ beyond [`BIAS_SIGMAS`]
/// from the pooled one while its own fit is at the noise (a bias step), or its scatter about
/// the pooled bias beyond [`RESIDUAL_RATIO`] times the other passes' noise (a wrong clock,
/// orbit or model). `None` where none is.
fn worst_offender(
    in_pool: &[usize],
    outcomes: &[PassOutcome],
    own: &[std::result::Result<Calibration, String>],
    scatter: &[f64],
) -> Option<(f64, usize, SetAsideReason, String)> {
    // The worst offender: (ratio to its threshold, pass, reason, detail).
    let mut worst: Option<(f64, usize, SetAsideReason, String)> = None;
    for (j, &p) in in_pool.iter().enumerate() {
        let o = &outcomes[p];
        // The noise yardstick is the other passes' (a pass is not its own): the median of
        // their own fits' residual RMS, or of their scatter at the pooled bias where none
        // has its own fit. Not the pooled fit's residual, which a bad pass inflates.
        let others = || in_pool.iter().enumerate().filter(|(i, _)| *i != j);
        let own_rms: Vec<f64> = others()
            .filter_map(|(_, q)| own[*q].as_ref().ok().map(|c| c.residual_rms_nt))
            .collect();
        let typical = if own_rms.is_empty() {
            let s: Vec<f64> = others().map(|(i, _)| scatter[i]).collect();
            if s.is_empty() {
                f64::INFINITY
            } else {
                median(s)
            }
        } else {
            median(own_rms)
        }
        .max(1.0);
        let own_fits = own[p]
            .as_ref()
            .is_ok_and(|c| c.residual_rms_nt <= RESIDUAL_RATIO * typical);
        let candidate = match (own_fits, o.bias_z) {
            (true, Some(z)) if z > BIAS_SIGMAS => Some((
                z / BIAS_SIGMAS,
                SetAsideReason::BiasStep,
                format!(
                    "its own bias differs from the pooled one by {z:.1} combined σ (> {BIAS_SIGMAS}) while its own fit leaves {:.0} nT",
                    own[p].as_ref().map_or(f64::NAN, |c| c.residual_rms_nt)
                ),
            )),
            (true, _) => None,
            (false, _) if o.residual_nt > RESIDUAL_RATIO * typical => Some((
                o.residual_nt / (RESIDUAL_RATIO * typical),
                SetAsideReason::Residual,
                format!(
                    "its readings miss |B_IGRF| by {:.0} nT (robust), {:.1}× the other passes' noise of {typical:.0} nT: a wrong clock, orbit or model",
                    o.residual_nt,
                    o.residual_nt / typical
                ),
            )),
            _ => None,
        };
        if let Some((ratio, reason, detail)) = candidate {
            if worst.as_ref().is_none_or(|w| ratio > w.0) {
                worst = Some((ratio, p, reason, detail));
            }
        }
    }
    worst
}

/// The readings of the final pool the pooled fit rejected, with their residual
/// `|B_meas − ΔB| − |B_IGRF|`; each pass's `used` counts the others.
fn set_aside_readings(
    passes: &[PassPairs],
    pooled: &Calibration,
    from: &[(usize, usize)],
    outcomes: &mut [PassOutcome],
) -> Vec<ReadingOutlier> {
    // The final pool: readings kept and rejected.
    let mut rejected = vec![false; from.len()];
    for i in &pooled.outliers {
        rejected[*i] = true;
    }
    let mut readings_set_aside = Vec::new();
    for (i, (p, k)) in from.iter().enumerate() {
        if rejected[i] {
            let r = (passes[*p].meas_nt[*k] - pooled.bias_nt).norm() - passes[*p].reference_nt[*k];
            readings_set_aside.push(ReadingOutlier {
                pass_id: passes[*p].id,
                index: *k,
                residual_nt: r,
            });
        } else {
            outcomes[*p].used += 1;
        }
    }
    readings_set_aside
}

/// The multi-pass calibration of `passes` (see the module's documentation): the pooled bias with
/// its honest 1σ, the scale where observable, and what was set aside and why.
///
/// Errors: [`Error::TooFewSamples`] when all the passes together have fewer than 10 readings;
/// the pooled fit's own errors ([`Error::NotObservable`], [`Error::NotConverged`]) otherwise.
pub fn calibrate_passes(passes: &[PassPairs]) -> Result<MultiPass> {
    check_pairs(passes)?;
    // Each pass's own bias, once: it does not depend on the pool.
    let own: Vec<std::result::Result<Calibration, String>> = passes
        .iter()
        .map(|p| {
            calibrate_robust(&p.meas_nt, &p.reference_nt, None, &[], false)
                .map_err(|e| e.to_string())
        })
        .collect();
    let mut outcomes = initial_outcomes(passes, &own);
    let mut active: Vec<bool> = passes.iter().map(|p| !p.meas_nt.is_empty()).collect();
    let mut warnings = Vec::new();
    let mut rounds = 0;
    let (pooled, from) = loop {
        rounds += 1;
        let Pool { meas, refs, from } = pool(passes, &active);
        let pooled = calibrate_robust(&meas, &refs, None, &[], false)?;
        // Each pass against the pooled bias.
        let mut scatter = Vec::new();
        for (p, pass) in passes.iter().enumerate().filter(|(p, _)| active[*p]) {
            let s = robust_sigma(&residuals(pass, &pooled.bias_nt));
            outcomes[p].residual_nt = s;
            scatter.push(s);
            outcomes[p].bias_z = own[p].as_ref().ok().map(|c| {
                (0..3)
                    .map(|i| {
                        (c.bias_nt[i] - pooled.bias_nt[i]).abs()
                            / c.bias_sigma_nt[i].hypot(pooled.bias_sigma_nt[i])
                    })
                    .fold(0.0, f64::max)
            });
        }
        let in_pool: Vec<usize> = (0..passes.len()).filter(|p| active[*p]).collect();
        let worst = worst_offender(&in_pool, &outcomes, &own, &scatter);
        let Some((_, p, reason, detail)) = worst else {
            break (pooled, from);
        };
        let in_pool = in_pool.len();
        let left = meas.len() - passes[p].meas_nt.len();
        if in_pool < MIN_PASSES_TO_JUDGE || left < MIN_READINGS {
            warnings.push(format!(
                "pass {} looks wrong ({detail}), but with {in_pool} passes and {left} readings left it cannot be told apart: kept",
                passes[p].id
            ));
            break (pooled, from);
        }
        active[p] = false;
        outcomes[p].set_aside = Some(reason);
        outcomes[p].detail = Some(detail);
    };
    let readings_set_aside = set_aside_readings(passes, &pooled, &from, &mut outcomes);
    // The scale, from the full fit on the same pool.
    let Pool { meas, refs, .. } = pool(passes, &active);
    let (mut bias, mut sigma, mut cov) = (
        pooled.bias_nt,
        pooled.bias_sigma_nt,
        pooled.covariance.fixed_view::<3, 3>(0, 0).into_owned(),
    );
    let (mut scale, mut scale_applied, mut scale_unobservable) = (None, false, None);
    match calibrate_robust(&meas, &refs, None, &[], true) {
        Ok(full) => {
            if scale_chi2(&full).is_some_and(|c| c > SCALE_CHI2_999) {
                scale_applied = true;
                bias = full.bias_nt;
                sigma = full.bias_sigma_nt;
                cov = full.covariance.fixed_view::<3, 3>(0, 0).into_owned();
            }
            scale = full.scale_sigma.map(|s| (full.scale, s));
        }
        Err(e) => scale_unobservable = Some(e.to_string()),
    }
    Ok(MultiPass {
        bias_nt: bias,
        bias_sigma_nt: sigma,
        bias_covariance: cov,
        scale,
        scale_applied,
        scale_unobservable,
        residual_rms_nt: pooled.residual_rms_nt,
        samples: pooled.samples,
        passes: outcomes,
        readings_set_aside,
        rounds,
        warnings,
    })
}
