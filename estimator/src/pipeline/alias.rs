//! Aliasing on a regularly spaced log: a body that turns whole turns between samples about a
//! principal axis gives the same readings as one that does not, so the rate found may be off by
//! `k·2π/Δt` about that axis with nothing in the fit to show it (a spin of 6 deg/s at 60 s
//! looks still: before this check the batch returned a full result 41–50° off at 1.06–1.12×
//! the noise, the gyro's bias absorbing the 6 deg/s).
//!
//! The check looks at the motion found (a local refit from an alias's start does not reach the
//! alias's own fit: tried on these logs, it lands 2–5× the noise from the truth, so it would
//! exclude true aliases). For each axis `ê` about which the motion found is a pure spin (the
//! principal axes of the batch's and of the nominal inertia, and the mean rate's direction),
//! and each `k = ±1`, the alias `Ω + k·(2π/Δt)·ê` is one the data cannot exclude unless
//! - the sample times are irregular enough for the alias's turn at them to leave a misfit
//!   ([`ALIAS_TIMING_CHI2`]);
//! - the motion found is not a pure spin about `ê` ([`ALIAS_PURE_SPIN_FRACTION`],
//!   [`ALIAS_SPIN_CONE`]): the alias then has other dynamics;
//! - the alias is faster than a plausible tumble ([`ALIAS_MAX_RATE_DPS`]);
//! - with a gyro, the alias would need a gyro bias beyond [`GYRO_BIAS_BOUND_DPS`].
//!
//! So a pure spin about a principal axis on a regular log is flagged wherever an alias of it is
//! a plausible tumble: 5 deg/s at 60 s as well as 6 deg/s (its alias, 1 deg/s the other way,
//! gives the same samples), whatever the torques over the pass might tell.
//!
//! A gyro bias found beyond that bound on a sparse log is flagged too, regular or not: it has
//! absorbed a rotation the samples do not show.
use super::SPARSE_SPACING_S;
use crate::attitude::attitude_matrix;
use crate::priors::GYRO_BIAS_BOUND_DPS;
use crate::reconstruction::{BatchResult, Pass};
use nalgebra::{Matrix3, Vector3};
use std::f64::consts::PI;

/// The alias is excluded by the timing where its turn at the sample times (`2π/Δt · δt_k`, the
/// times' offsets from a regular grid) would misfit the readings by `χ²` beyond this (5σ of
/// one degree of freedom): the field moves by `|B × ê|` per radian.
const ALIAS_TIMING_CHI2: f64 = 25.0;
/// The motion found is a pure spin about `ê` where its rate across `ê` (RMS over the pass) is
/// below this fraction of the alias's `2π/Δt`. Measured: motions found still or spinning about
/// a principal axis have 0.002–0.06 deg/s across it (the orbital rate); tumbles at 0.9–6 deg/s
/// 0.57 deg/s or more (at 60 s the bound is 0.18 deg/s, at 30 s 0.36 deg/s).
const ALIAS_PURE_SPIN_FRACTION: f64 = 0.03;
/// A motion found that is not near rest (its rate beyond that bound) is a pure spin about `ê`
/// only where its rate across `ê` is also below this fraction of its rate (a cone of 6°): pure
/// spins found at 1 and 5 deg/s show 5.5 % and 1 % (the orbital rate).
const ALIAS_SPIN_CONE: f64 = 0.1;
/// An alias faster than this [deg/s] is not a CubeSat's tumble (tip-off rates are a few deg/s;
/// five times the fastest tumble of the accuracy runs): at 10 s spacing and below the aliases
/// (36 deg/s and more) are beyond it.
const ALIAS_MAX_RATE_DPS: f64 = 30.0;
/// A gyro bias is beyond the bound where it exceeds it by this many of its σ on some axis.
const GYRO_BIAS_BOUND_SIGMA: f64 = 3.0;
/// Sample times further off a regular grid than this fraction of the spacing make the log
/// irregular (no alias to check).
const MAX_GRID_OFFSET_FRACTION: f64 = 0.25;

/// A regular grid of the sample times: its spacing [s] and the times' offsets from it [s].
struct Grid {
    spacing_s: f64,
    offsets_s: Vec<(usize, f64)>,
}

/// The median spacing of the samples with a magnetometer reading [s] and, where their times lie
/// on a grid, that grid.
fn sample_times(pass: &Pass) -> Option<(f64, Option<Grid>)> {
    let ks: Vec<usize> = (0..pass.len())
        .filter(|k| pass.mag_nt[*k].is_some())
        .collect();
    let first = pass.t_s[*ks.first()?];
    let mut gaps: Vec<f64> = ks
        .windows(2)
        .map(|w| pass.t_s[w[1]] - pass.t_s[w[0]])
        .collect();
    gaps.sort_by(f64::total_cmp);
    let median = *gaps.get(gaps.len() / 2)?;
    Some((median, grid(pass, &ks, first, median)))
}

/// The times of the samples `ks` fitted to `t₀ + n·Δt` (least squares in `t₀` and `Δt`, `n`
/// from the median spacing), or `None` where they are not on such a grid.
fn grid(pass: &Pass, ks: &[usize], first: f64, median: f64) -> Option<Grid> {
    if median <= 0.0 {
        return None;
    }
    let n: Vec<f64> = ks
        .iter()
        .map(|k| ((pass.t_s[*k] - first) / median).round())
        .collect();
    let m = ks.len() as f64;
    let (sn, st) = (
        n.iter().sum::<f64>() / m,
        ks.iter().map(|k| pass.t_s[*k]).sum::<f64>() / m,
    );
    let snn: f64 = n.iter().map(|x| (x - sn).powi(2)).sum();
    if snn <= 0.0 {
        return None;
    }
    let spacing_s = ks
        .iter()
        .zip(&n)
        .map(|(k, x)| (x - sn) * (pass.t_s[*k] - st))
        .sum::<f64>()
        / snn;
    let offsets_s: Vec<(usize, f64)> = ks
        .iter()
        .zip(&n)
        .map(|(k, x)| (*k, pass.t_s[*k] - st - spacing_s * (x - sn)))
        .collect();
    let worst = offsets_s.iter().map(|o| o.1.abs()).fold(0.0, f64::max);
    (worst <= MAX_GRID_OFFSET_FRACTION * spacing_s).then_some(Grid {
        spacing_s,
        offsets_s,
    })
}

/// Why the motion found on this log cannot be trusted for aliasing, in numbers, or `None`.
/// `gyro` is the gyro bias found and its 1σ [deg/s]; `noise_nt` the magnetometer's noise.
pub(super) fn aliased(
    pass: &Pass,
    batch: &BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    noise_nt: f64,
) -> Option<String> {
    let (median, grid) = sample_times(pass)?;
    if median <= SPARSE_SPACING_S {
        return None;
    }
    let beyond = gyro.filter(|(b, s)| {
        (0..3).any(|i| b[i].abs() - GYRO_BIAS_BOUND_SIGMA * s[i] > GYRO_BIAS_BOUND_DPS)
    });
    let head = match &grid {
        Some(g) => format!(
            "samples {:.1} s apart, regular within {:.3} s",
            g.spacing_s,
            g.offsets_s.iter().map(|o| o.1.abs()).fold(0.0, f64::max)
        ),
        None => format!("samples {median:.1} s apart (median), not on a regular grid"),
    };
    let bound = |b: &Vector3<f64>| {
        format!(
            "[{:.2}, {:.2}, {:.2}] deg/s, beyond the bound of {GYRO_BIAS_BOUND_DPS} deg/s per axis",
            b.x, b.y, b.z
        )
    };
    let found = grid
        .as_ref()
        .and_then(|g| first_alias(pass, batch, gyro, noise_nt, g).map(|a| (a, g.spacing_s)));
    let Some((alias, spacing_s)) = found else {
        return beyond.map(|(b, _)| {
            format!(
                "{head}: the gyro bias found is {}: it has absorbed a rotation the samples do not show; the attitude is not trusted",
                bound(&b)
            )
        });
    };
    let step_dps = (2.0 * PI / spacing_s).to_degrees();
    let found = if alias.found_rate_dps <= ALIAS_PURE_SPIN_FRACTION * step_dps {
        "from rest".to_string()
    } else {
        format!("from the spin found ({:.2} deg/s)", alias.found_rate_dps)
    };
    let gyro_text = match (gyro, beyond) {
        (Some(_), Some((b, _))) => format!(
            "; the gyro bias found is {}, the alias's [{:.2}, {:.2}, {:.2}] deg/s",
            bound(&b),
            alias.gyro_bias_dps.x,
            alias.gyro_bias_dps.y,
            alias.gyro_bias_dps.z
        ),
        (Some(_), None) => format!(
            "; the gyro cannot tell them apart (the alias's bias, [{:.2}, {:.2}, {:.2}] deg/s, is within the bound of {GYRO_BIAS_BOUND_DPS} deg/s)",
            alias.gyro_bias_dps.x, alias.gyro_bias_dps.y, alias.gyro_bias_dps.z
        ),
        _ => String::new(),
    };
    Some(format!(
        "{head}: a spin of {step_dps:.1} deg/s (one turn per sample) about the body axis [{:.2}, {:.2}, {:.2}] is indistinguishable {found} (a motion of {:.1} deg/s that fits the samples as well, timing misfit χ² {:.1}){gyro_text}; the attitude is aliased",
        alias.axis.x,
        alias.axis.y,
        alias.axis.z,
        alias.rate_dps,
        alias.timing_chi2
    ))
}

/// An alias of the motion found that the data cannot exclude.
struct Alias {
    axis: Vector3<f64>,
    /// RMS over the pass of the motion found and of the alias [deg/s].
    found_rate_dps: f64,
    rate_dps: f64,
    timing_chi2: f64,
    /// The gyro bias the alias would need [deg/s] (zero without a gyro).
    gyro_bias_dps: Vector3<f64>,
}

/// The alias (about the principal axes, or the mean rate's direction where the motion found is a
/// spin, `k = ±1`) that passes none of the exclusions of the module's rule; where there is a
/// gyro, the one needing the smallest gyro bias (they are all aliases; that one is the
/// likeliest).
fn first_alias(
    pass: &Pass,
    batch: &BatchResult,
    gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    noise_nt: f64,
    grid: &Grid,
) -> Option<Alias> {
    let step = 2.0 * PI / grid.spacing_s;
    let omega: Vec<Vector3<f64>> = batch.states.iter().map(|s| s.omega_abs_rad_s).collect();
    let n = omega.len().max(1) as f64;
    let rms = |f: &dyn Fn(&Vector3<f64>) -> f64| {
        (omega.iter().map(|w| f(w).powi(2)).sum::<f64>() / n).sqrt()
    };
    let pure_spin = ALIAS_PURE_SPIN_FRACTION * step;
    // An inertia the batch estimated on a motion near rest is poorly observed: the nominal
    // one's axes are candidates too.
    let inertias: Vec<Matrix3<f64>> = batch
        .inertia_kgm2
        .into_iter()
        .chain([batch.search_inertia_kgm2])
        .collect();
    let mean = omega.iter().sum::<Vector3<f64>>() / n;
    // A motion found near rest has no axis of its own (its mean rate is the orbit's).
    let axes = inertias
        .iter()
        .flat_map(|j| {
            let eig = j.symmetric_eigen();
            (0..3).map(move |i| Vector3::from(eig.eigenvectors.column(i)))
        })
        .chain((mean.norm() > pure_spin).then(|| mean.normalize()));
    let found_rate_dps = rms(&|w| w.norm()).to_degrees();
    let mut aliases = Vec::new();
    let still = found_rate_dps.to_radians() <= pure_spin;
    for axis in axes {
        let across = rms(&|w| w.cross(&axis).norm());
        // A motion found near rest aliases about any principal axis; a spin only about its own
        // axis, within a narrow cone (a slow tumble a few tens of degrees off an axis is within
        // the first bound but has other dynamics than its alias).
        if across > pure_spin || (!still && across > ALIAS_SPIN_CONE * found_rate_dps.to_radians())
        {
            continue;
        }
        let timing_chi2: f64 = grid
            .offsets_s
            .iter()
            .map(|(k, dt)| {
                let b = attitude_matrix(&batch.states[*k].q) * pass.samples[*k].b_orb_nt;
                (step * dt * b.cross(&axis).norm() / noise_nt).powi(2)
            })
            .sum();
        if timing_chi2 > ALIAS_TIMING_CHI2 {
            continue;
        }
        for k in [1.0, -1.0] {
            let shift = axis * (k * step);
            let rate_dps = rms(&|w| (w + shift).norm()).to_degrees();
            if rate_dps > ALIAS_MAX_RATE_DPS {
                continue;
            }
            // `ω_gyro = Ω + b`: the alias's rate needs the bias less its shift.
            let gyro_bias_dps =
                gyro.map_or(Vector3::zeros(), |(b, _)| b - shift.map(f64::to_degrees));
            let plausible = gyro.is_none_or(|(_, s)| {
                (0..3).all(|i| {
                    gyro_bias_dps[i].abs() - GYRO_BIAS_BOUND_SIGMA * s[i] <= GYRO_BIAS_BOUND_DPS
                })
            });
            if plausible {
                aliases.push(Alias {
                    axis: axis * k,
                    found_rate_dps,
                    rate_dps,
                    timing_chi2,
                    gyro_bias_dps,
                });
            }
        }
    }
    aliases
        .into_iter()
        .min_by(|a, b| a.gyro_bias_dps.norm().total_cmp(&b.gyro_bias_dps.norm()))
}
