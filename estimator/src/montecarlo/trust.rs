//! The trust runs: the whole chain on passes with a step, spikes, jitter and a gap, scored
//! against the truth in one table of figures and targets.
use super::*;

/// One model-error pass run through the whole chain in its variants: as it is, with spikes,
/// with a 1000 nT bias step at 30 min, with time-tag jitter and a 3-minute gap, and under
/// on-board control with the torquers' field on the magnetometer.
#[derive(Debug, Clone, Serialize, Default)]
pub struct TrustRun {
    pub rate_dps: f64,
    /// Model errors, no spikes.
    pub batch_bias_error_nt: f64,
    pub batch_attitude_rms_deg: f64,
    pub batch_nees: f64,
    pub ekf_final_bias_error_nt: f64,
    pub ekf_final_bias_nees: f64,
    pub ekf_attitude_rms_last20_deg: f64,
    pub smoother_attitude_nees: f64,
    pub false_steps: usize,
    pub verdict: String,
    pub refusals: usize,
    pub seconds: f64,
    /// With 1 % spikes of 10–30 µT.
    pub spikes_batch_bias_error_nt: f64,
    pub spikes_batch_attitude_rms_deg: f64,
    pub spikes_ekf_final_bias_error_nt: f64,
    pub spikes_outliers: usize,
    pub spikes_injected: usize,
    /// With a 1000 nT step at 1800 s.
    pub step_found_after_s: Option<f64>,
    pub step_ekf_bias_error_10min_nt: f64,
    pub step_ekf_final_bias_error_nt: f64,
    pub step_uplink_bias_error_nt: f64,
    pub step_verdict: String,
    /// Why a found step could not be modelled, if it could not.
    pub step_model_failure: Option<String>,
    /// With 30 ms jitter and a 180 s gap.
    pub jitter_batch_bias_error_nt: f64,
    pub jitter_batch_attitude_rms_deg: f64,
    /// Control on board, coupling C of about 60 000 nT per A·m².
    pub coupling_batch_bias_error_nt: f64,
    pub coupling_batch_attitude_rms_deg: f64,
    pub coupling_c_error_nt_per_am2: f64,
    pub coupling_c_sigma_nt_per_am2: f64,
    pub coupling_ekf_final_bias_error_nt: f64,
    pub coupling_peak_field_nt: f64,
    pub error: Option<String>,
}

/// The scenario simulated and run through the whole chain.
fn run_chain(sc: &Scenario) -> Result<(Simulation, FullReport)> {
    let sim = simulate(sc)?;
    let report = chain(&sim)?;
    Ok((sim, report))
}

/// NEES per dof of the batch's nine state-and-bias parameters against the truth, `eᵀP⁻¹e/9`
/// with `P` the batch's covariance, in the frame the batch estimated them (the bias corrected by
/// the calibration's `(I + D)⁻¹` where its scale was applied).
pub(super) fn batch_nees(r: &FullReport, sc: &Scenario, sim: &Simulation) -> f64 {
    let m = r
        .calibration
        .full
        .as_ref()
        .filter(|_| r.calibration.scale_applied)
        .map(|f| Matrix3::from_fn(|i, j| f.scale_matrix[i][j]) + Matrix3::identity())
        .unwrap_or_else(Matrix3::identity);
    let lu = m.lu();
    let bias_true = lu
        .solve(&Vector3::from(sc.mag_bias_nt))
        .unwrap_or_else(Vector3::zeros);
    let bias_est = lu
        .solve(&Vector3::from(r.batch.mag_bias_nt))
        .unwrap_or_else(Vector3::zeros);
    let e_att = rotation_between(&Quat::from(r.batch.initial_q), &Quat::from(sim.truth[0].q));
    let e_w = Vector3::from(sim.truth[0].omega_abs_dps).map(f64::to_radians)
        - Vector3::from(r.batch.initial_omega_abs_dps).map(f64::to_radians);
    let cov = DMatrix::from_fn(9, 9, |i, j| r.batch.covariance[i][j]);
    nees9(&e_att, &e_w, &(bias_true - bias_est), cov).1
}

/// One [`TrustRun`].
pub fn trust_run(
    sc: Scenario,
    rng: &mut ChaCha8Rng,
    now_s: &(dyn Fn() -> f64 + Sync),
) -> Result<TrustRun> {
    let mut sc = sc;
    add_model_errors(&mut sc, rng);
    let mut out = TrustRun {
        rate_dps: Vector3::from(sc.omega_rel0_dps).norm(),
        ..TrustRun::default()
    };
    let t = now_s();
    let (sim, r) = run_chain(&sc)?;
    out.seconds = now_s() - t;
    let last = sim.truth.len() - 1;
    clean_figures(&mut out, &sim, &r, &sc);
    spike_figures(&mut out, &sc, &sim, last)?;
    step_figures(&mut out, &sc, rng, last)?;
    let mut jittery = sc.clone();
    jittery.time_jitter_s = Some(JITTER_S);
    jittery.gap_s = Some(GAP_S);
    let (sim_j, rj) = run_chain(&jittery)?;
    out.jitter_batch_bias_error_nt = bias_error(rj.batch.mag_bias_nt, &sim_j, 0);
    out.jitter_batch_attitude_rms_deg = attitude_rms(&rj.series.batch_q, &sim_j, 0);
    coupling_figures(&mut out, &sc, rng, last)?;
    Ok(out)
}

/// The figures of the pass as simulated: the batch's and the filter's errors against the
/// truth, their NEES, and what the gate said.
fn clean_figures(out: &mut TrustRun, sim: &Simulation, r: &FullReport, sc: &Scenario) {
    let n = sim.truth.len();
    let last = n - 1;
    out.batch_bias_error_nt = bias_error(r.batch.mag_bias_nt, sim, 0);
    out.batch_attitude_rms_deg = attitude_rms(&r.series.batch_q, sim, 0);
    out.batch_nees = batch_nees(r, sc, sim);
    let e = Vector3::from(r.ekf.final_mag_bias_nt) - Vector3::from(sim.truth[last].mag_bias_nt);
    out.ekf_final_bias_error_nt = e.amax();
    out.ekf_final_bias_nees = (0..3)
        .map(|i| (e[i] / r.ekf.final_mag_bias_sigma_nt[i]).powi(2))
        .sum::<f64>()
        / 3.0;
    out.ekf_attitude_rms_last20_deg =
        attitude_rms(&r.series.ekf_q, sim, n.saturating_sub(LAST_20MIN_SAMPLES));
    // Smoother attitude NEES per axis over the pass after the first 10 minutes: the error
    // `δθ` of `q_true = δq(δθ) ⊗ q̂` against the smoother's per-axis σ.
    let mut nees = Vec::new();
    for k in (SETTLED_FROM_SAMPLE..n).step_by(NEES_STRIDE_SAMPLES) {
        let d = rotation_between(
            &Quat::from(r.series.smoother_q[k]),
            &Quat::from(sim.truth[k].q),
        );
        let s = r.series.smoother_attitude_sigma_deg[k];
        nees.push(
            (0..3)
                .map(|i| (d[i] / s[i].to_radians()).powi(2))
                .sum::<f64>()
                / 3.0,
        );
    }
    out.smoother_attitude_nees = nees.iter().sum::<f64>() / nees.len().max(1) as f64;
    out.false_steps = r.ekf.bias_steps_at.len() + r.ekf.gyro_variant_bias_steps_at.len();
    out.verdict = r.consistency.verdict.clone();
    out.refusals = r.uplink.refusals.len();
}

/// The same pass with magnetometer spikes: the errors, and the outliers found against those
/// injected.
fn spike_figures(out: &mut TrustRun, sc: &Scenario, sim: &Simulation, last: usize) -> Result<()> {
    let mut spiky = sc.clone();
    spiky.mag_spikes = Some(Spikes {
        fraction: SPIKE_FRACTION,
        min_nt: SPIKE_MIN_NT,
        max_nt: SPIKE_MAX_NT,
    });
    let (sim_s, rs) = run_chain(&spiky)?;
    out.spikes_batch_bias_error_nt = bias_error(rs.batch.mag_bias_nt, &sim_s, 0);
    out.spikes_batch_attitude_rms_deg = attitude_rms(&rs.series.batch_q, &sim_s, 0);
    out.spikes_ekf_final_bias_error_nt = bias_error(rs.ekf.final_mag_bias_nt, &sim_s, last);
    out.spikes_outliers = rs.outliers.count;
    out.spikes_injected = sim_s
        .telemetry
        .samples
        .iter()
        .zip(&sim.telemetry.samples)
        .filter(|(a, b)| {
            (0..3).any(|i| {
                (a.mag_nt[i].unwrap_or(0.0) - b.mag_nt[i].unwrap_or(0.0)).abs() > SPIKE_DETECT_NT
            })
        })
        .count();
    Ok(())
}

/// The same pass with a bias step of [`TRUST_STEP_NT`] on x at [`TRUST_STEP_AT_S`] (its sign
/// drawn from `rng`): when the filter found it, and the errors after it.
fn step_figures(
    out: &mut TrustRun,
    sc: &Scenario,
    rng: &mut ChaCha8Rng,
    last: usize,
) -> Result<()> {
    let mut stepped = sc.clone();
    stepped.mag_bias_step = Some(BiasStep {
        at_s: TRUST_STEP_AT_S,
        delta_nt: [
            TRUST_STEP_NT * rng.random_range(-1.0f64..1.0).signum(),
            0.0,
            0.0,
        ],
    });
    let (sim_b, rb) = run_chain(&stepped)?;
    let start = crate::time::parse_utc(&sc.start)?;
    out.step_found_after_s = rb
        .ekf
        .bias_steps_at
        .iter()
        .filter_map(|t| crate::time::parse_utc(t).ok())
        .map(|t| crate::time::seconds_between(&start, &t) - TRUST_STEP_AT_S)
        .find(|dt| *dt >= EARLY_DETECTION_S);
    let k10 = TRUST_AFTER_STEP_SAMPLE.min(last);
    out.step_ekf_bias_error_10min_nt = bias_error(rb.series.ekf_mag_bias_nt[k10], &sim_b, k10);
    out.step_ekf_final_bias_error_nt = bias_error(rb.ekf.final_mag_bias_nt, &sim_b, last);
    out.step_uplink_bias_error_nt = bias_error(rb.uplink.mag_bias_nt, &sim_b, last);
    out.step_verdict = rb.consistency.verdict.clone();
    out.step_model_failure = rb.unobservable.get("bias_step_model").cloned();
    Ok(())
}

/// The same pass with the torquers on and their field on the magnetometer (a coupling `C`
/// drawn from `rng`): the errors, the peak field of the torquers, and `C`'s error and σ.
fn coupling_figures(
    out: &mut TrustRun,
    sc: &Scenario,
    rng: &mut ChaCha8Rng,
    last: usize,
) -> Result<()> {
    let mut coupled = sc.clone();
    coupled.k_omega = Some(COUPLED_K_OMEGA);
    coupled.k_a = Some(COUPLED_K_A);
    coupled.dipole_max_am2 = Some(COUPLED_DIPOLE_MAX_AM2);
    let c = COUPLING_NT_PER_AM2;
    let coupling = Matrix3::from_fn(|i, j| {
        if i == j {
            c * rng.random_range(COUPLING_DIAGONAL_RANGE)
        } else {
            c * rng.random_range(COUPLING_OFF_DIAGONAL_RANGE)
        }
    });
    coupled.torquer_coupling_nt_per_am2 = Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| coupling[(i, j)])
    }));
    let (sim_c, rc) = run_chain(&coupled)?;
    out.coupling_batch_bias_error_nt = bias_error(rc.batch.mag_bias_nt, &sim_c, 0);
    out.coupling_batch_attitude_rms_deg = attitude_rms(&rc.series.batch_q, &sim_c, 0);
    out.coupling_ekf_final_bias_error_nt = bias_error(rc.ekf.final_mag_bias_nt, &sim_c, last);
    out.coupling_peak_field_nt = sim_c
        .telemetry
        .samples
        .iter()
        .filter_map(|s| {
            Some(Vector3::new(
                s.dipole_am2[0]?,
                s.dipole_am2[1]?,
                s.dipole_am2[2]?,
            ))
        })
        .map(|d| (coupling * d).norm())
        .fold(0.0, f64::max);
    if let (Some(est), Some(sig)) = (
        rc.batch.coupling_nt_per_am2,
        rc.batch.coupling_sigma_nt_per_am2,
    ) {
        let est = Matrix3::from_fn(|i, j| est[i][j]);
        out.coupling_c_error_nt_per_am2 = (est - coupling).amax();
        out.coupling_c_sigma_nt_per_am2 = sig.iter().flatten().cloned().fold(0.0, f64::max);
    } else {
        out.coupling_c_error_nt_per_am2 = f64::NAN;
    }
    Ok(())
}

/// What a trust figure must meet.
#[derive(Debug, Clone, Copy, Serialize)]
pub enum Target {
    /// At most this.
    AtMost(f64),
    /// At least this.
    AtLeast(f64),
    /// Within this range (both ends included).
    Within(f64, f64),
}

/// One row of the trust table: a figure over the passes, its target, met or not, and how the
/// value is written (decimals, unit).
#[derive(Debug, Clone, Serialize)]
pub struct TrustRow {
    pub what: &'static str,
    pub value: f64,
    pub target: Target,
    pub digits: usize,
    pub unit: &'static str,
    pub met: bool,
}

/// The trust runs in figures.
#[derive(Debug, Clone, Serialize)]
pub struct TrustSummary {
    pub passes: usize,
    pub failed: usize,
    pub rows: Vec<TrustRow>,
    /// Every target met.
    pub all_met: bool,
    pub spikes_outliers: usize,
    pub spikes_injected: usize,
    /// Passes whose verdict was `consistent`: clean, and with a step.
    pub consistent_clean: usize,
    pub consistent_step: usize,
    pub coupling_peak_field_worst_nt: f64,
    pub coupling_c_error_worst_nt_per_am2: f64,
    pub coupling_c_sigma_worst_nt_per_am2: f64,
    pub coupling_ekf_final_bias_error_worst_nt: f64,
    pub seconds_mean: f64,
    pub seconds_worst: f64,
    pub failures: Vec<String>,
}

/// A ratio's denominator floor, against division by zero.
const RATIO_FLOOR: f64 = 1e-9;
/// The spike ratios' floors: errors below these are at the noise either way [nT].
const SPIKE_BATCH_FLOOR_NT: f64 = 10.0;
const SPIKE_EKF_FLOOR_NT: f64 = 20.0;

/// How a trust figure is taken from the passes.
enum Figure {
    /// The largest over the passes.
    Worst(fn(&TrustRun) -> f64),
    /// The sum over the passes.
    Sum(fn(&TrustRun) -> f64),
    /// The mean over the passes.
    Mean(fn(&TrustRun) -> f64),
    /// The largest ratio `a/max(b, 1e-9)` over the passes.
    WorstRatio(fn(&TrustRun) -> f64, fn(&TrustRun) -> f64),
}

/// A row of the trust table: what, how, target, decimals, unit.
type RowSpec = (&'static str, Figure, Target, usize, &'static str);

/// The trust table: the pass as simulated, then its variants.
fn trust_rows() -> Vec<RowSpec> {
    let mut rows = clean_rows();
    rows.extend(variant_rows());
    rows
}

/// The rows of the pass as simulated: errors, false steps, NEES.
fn clean_rows() -> Vec<RowSpec> {
    use Figure::*;
    use Target::*;
    let nees = Within(NEES_RANGE.0, NEES_RANGE.1);
    vec![
        (
            "batch bias error",
            Worst(|r| r.batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "batch attitude RMS",
            Worst(|r| r.batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
        (
            "EKF final bias error",
            Worst(|r| r.ekf_final_bias_error_nt),
            AtMost(100.0),
            1,
            " nT",
        ),
        (
            "EKF attitude RMS, last 20 min",
            Worst(|r| r.ekf_attitude_rms_last20_deg),
            AtMost(1.0),
            3,
            "°",
        ),
        (
            "false bias steps (all passes)",
            Sum(|r| r.false_steps as f64),
            AtMost(0.0),
            0,
            "",
        ),
        (
            "mean NEES per dof, batch (9 parameters)",
            Mean(|r| r.batch_nees),
            nees,
            2,
            "",
        ),
        (
            "mean NEES per dof, EKF final bias",
            Mean(|r| r.ekf_final_bias_nees),
            nees,
            2,
            "",
        ),
        (
            "mean NEES per dof, smoother attitude",
            Mean(|r| r.smoother_attitude_nees),
            nees,
            2,
            "",
        ),
    ]
}

/// The rows of the variants: spikes, a bias step, jitter and a gap, the torquers' coupling.
fn variant_rows() -> Vec<RowSpec> {
    use Figure::*;
    use Target::*;
    vec![
        (
            "spikes: batch bias error / without spikes (floor 10 nT)",
            WorstRatio(
                |r| r.spikes_batch_bias_error_nt.max(SPIKE_BATCH_FLOOR_NT),
                |r| r.batch_bias_error_nt.max(SPIKE_BATCH_FLOOR_NT),
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "spikes: batch attitude RMS / without spikes",
            WorstRatio(
                |r| r.spikes_batch_attitude_rms_deg,
                |r| r.batch_attitude_rms_deg,
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "spikes: EKF final bias error / without spikes (floor 20 nT)",
            WorstRatio(
                |r| r.spikes_ekf_final_bias_error_nt.max(SPIKE_EKF_FLOOR_NT),
                |r| r.ekf_final_bias_error_nt.max(SPIKE_EKF_FLOOR_NT),
            ),
            AtMost(1.5),
            2,
            "×",
        ),
        (
            "1000 nT step: found after",
            Worst(|r| r.step_found_after_s.unwrap_or(f64::INFINITY)),
            AtMost(300.0),
            0,
            " s",
        ),
        (
            "1000 nT step: EKF bias error 10 min after",
            Worst(|r| r.step_ekf_bias_error_10min_nt),
            AtMost(300.0),
            1,
            " nT",
        ),
        (
            "1000 nT step: uplink bias error",
            Worst(|r| r.step_uplink_bias_error_nt),
            AtMost(100.0),
            1,
            " nT",
        ),
        (
            "jitter 30 ms + 180 s gap: batch bias error",
            Worst(|r| r.jitter_batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "jitter 30 ms + 180 s gap: batch attitude RMS",
            Worst(|r| r.jitter_batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
        (
            "coupling: batch bias error",
            Worst(|r| r.coupling_batch_bias_error_nt),
            AtMost(50.0),
            1,
            " nT",
        ),
        (
            "coupling: batch attitude RMS",
            Worst(|r| r.coupling_batch_attitude_rms_deg),
            AtMost(0.3),
            3,
            "°",
        ),
    ]
}

/// The trust runs against their targets.
pub fn trust_summary(runs: &[TrustRun]) -> TrustSummary {
    let ok: Vec<&TrustRun> = runs.iter().filter(|r| r.error.is_none()).collect();
    let worst_of = |f: &dyn Fn(&TrustRun) -> f64| worst(ok.iter().map(|r| f(r)));
    let mean_of = |f: &dyn Fn(&TrustRun) -> f64| mean(ok.iter().map(|r| f(r)), ok.len());
    let rows: Vec<TrustRow> = trust_rows()
        .into_iter()
        .map(|(what, figure, target, digits, unit)| {
            let value = match figure {
                Figure::Worst(f) => worst_of(&f),
                Figure::Sum(f) => ok.iter().map(|r| f(r)).sum(),
                Figure::Mean(f) => mean_of(&f),
                Figure::WorstRatio(a, b) => worst(ok.iter().map(|r| a(r) / b(r).max(RATIO_FLOOR))),
            };
            let met = sparse::met(value, target);
            TrustRow {
                what,
                value,
                target,
                digits,
                unit,
                met,
            }
        })
        .collect();
    TrustSummary {
        passes: runs.len(),
        failed: runs.len() - ok.len(),
        all_met: rows.iter().all(|r| r.met),
        rows,
        spikes_outliers: ok.iter().map(|r| r.spikes_outliers).sum(),
        spikes_injected: ok.iter().map(|r| r.spikes_injected).sum(),
        consistent_clean: ok.iter().filter(|r| r.verdict == "consistent").count(),
        consistent_step: ok.iter().filter(|r| r.step_verdict == "consistent").count(),
        coupling_peak_field_worst_nt: worst_of(&|r| r.coupling_peak_field_nt),
        coupling_c_error_worst_nt_per_am2: worst_of(&|r| r.coupling_c_error_nt_per_am2),
        coupling_c_sigma_worst_nt_per_am2: worst_of(&|r| r.coupling_c_sigma_nt_per_am2),
        coupling_ekf_final_bias_error_worst_nt: worst_of(&|r| r.coupling_ekf_final_bias_error_nt),
        seconds_mean: mean_of(&|r| r.seconds),
        seconds_worst: worst_of(&|r| r.seconds),
        failures: runs.iter().filter_map(|r| r.error.clone()).collect(),
    }
}
