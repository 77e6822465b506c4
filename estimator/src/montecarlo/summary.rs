//! The figures of the accuracy runs, per kind, as typed summaries for the caller to print.
use super::*;

/// The exact-model runs in figures (over the runs at the global minimum where said).
#[derive(Debug, Clone, Serialize)]
pub struct ExactSummary {
    pub runs: usize,
    pub global_minimum: usize,
    /// At the global minimum: the initial attitude error RMS and its Cramér–Rao bound [deg].
    pub initial_attitude_rms_deg: f64,
    pub crb_initial_attitude_deg: f64,
    /// At the global minimum: the bias error RMS and its Cramér–Rao bound per axis [nT].
    pub mag_bias_rms_nt: [f64; 3],
    pub crb_mag_bias_nt: [f64; 3],
    /// At the global minimum: mean NEES per parameter.
    pub mean_nees: f64,
    pub attitude_rms_mean_deg: f64,
    pub attitude_rms_worst_deg: f64,
    pub gyro_bias_worst_dps: f64,
    /// Over the runs that did not fail [s].
    pub seconds_mean: f64,
    pub seconds_worst: f64,
}

/// The model-error runs in figures (over the runs that did not fail).
#[derive(Debug, Clone, Serialize)]
pub struct ModelErrorSummary {
    pub runs: usize,
    pub attitude_rms_mean_deg: f64,
    pub attitude_rms_worst_deg: f64,
    pub mag_bias_worst_nt: f64,
    pub gyro_bias_worst_dps: f64,
    pub residual_rms_worst_nt: f64,
    /// Runs that estimated extras besides the nine state-and-bias parameters.
    pub with_extras: usize,
    pub ok: usize,
}

/// The EKF runs in figures (over the runs that did not fail).
#[derive(Debug, Clone, Serialize)]
pub struct EkfSummary {
    pub runs: usize,
    pub attitude_after_20min_worst_deg: f64,
    pub bias_after_20min_worst_nt: f64,
    pub bias_10min_after_step_worst_nt: f64,
    pub filter_attitude_rms_mean_deg: f64,
    pub smoother_attitude_rms_mean_deg: f64,
    pub smoother_better: usize,
    pub ok: usize,
}

/// The ok runs of `runs`.
fn ok_runs(runs: &[Run]) -> Vec<&Run> {
    runs.iter().filter(|r| r.error.is_none()).collect()
}

/// The exact-model summary, None where every run failed.
pub fn exact_summary(exact: &[Run]) -> Option<ExactSummary> {
    let ex = ok_runs(exact);
    if ex.is_empty() {
        return None;
    }
    let at_min: Vec<&Run> = ex.iter().copied().filter(|r| r.global_minimum).collect();
    let of = |f: &dyn Fn(&Run) -> f64| at_min.iter().map(|r| f(r)).collect::<Vec<_>>();
    let secs: Vec<f64> = ex.iter().map(|r| r.seconds).collect();
    Some(ExactSummary {
        runs: exact.len(),
        global_minimum: exact.iter().filter(|r| r.global_minimum).count(),
        initial_attitude_rms_deg: rms(&of(&|r| r.initial_attitude_deg)),
        crb_initial_attitude_deg: rms(&of(&|r| r.crb_initial_attitude_deg)),
        mag_bias_rms_nt: std::array::from_fn(|i| rms(&of(&|r| r.mag_bias_error_nt[i]))),
        crb_mag_bias_nt: std::array::from_fn(|i| rms(&of(&|r| r.crb_mag_bias_nt[i]))),
        mean_nees: mean(at_min.iter().map(|r| r.nees), at_min.len()),
        attitude_rms_mean_deg: mean(at_min.iter().map(|r| r.attitude_rms_deg), at_min.len()),
        attitude_rms_worst_deg: worst(at_min.iter().map(|r| r.attitude_rms_deg)),
        gyro_bias_worst_dps: worst(
            at_min
                .iter()
                .flat_map(|r| r.gyro_bias_error_dps)
                .map(f64::abs),
        ),
        seconds_mean: secs.iter().sum::<f64>() / secs.len() as f64,
        seconds_worst: worst(secs.iter().copied()),
    })
}

/// The model-error summary, None where every run failed.
pub fn model_error_summary(model: &[Run]) -> Option<ModelErrorSummary> {
    let me = ok_runs(model);
    if me.is_empty() {
        return None;
    }
    Some(ModelErrorSummary {
        runs: model.len(),
        attitude_rms_mean_deg: me.iter().map(|r| r.attitude_rms_deg).sum::<f64>() / me.len() as f64,
        attitude_rms_worst_deg: worst(me.iter().map(|r| r.attitude_rms_deg)),
        mag_bias_worst_nt: worst(me.iter().flat_map(|r| r.mag_bias_error_nt).map(f64::abs)),
        gyro_bias_worst_dps: worst(me.iter().flat_map(|r| r.gyro_bias_error_dps).map(f64::abs)),
        residual_rms_worst_nt: worst(me.iter().map(|r| r.residual_rms_nt)),
        with_extras: me.iter().filter(|r| r.estimated.len() > 9).count(),
        ok: me.len(),
    })
}

/// The EKF runs that did not fail.
pub fn ekf_ok(ekf: &[std::result::Result<EkfRun, String>]) -> Vec<&EkfRun> {
    ekf.iter().filter_map(|r| r.as_ref().ok()).collect()
}

/// The EKF summary, None where every run failed.
pub fn ekf_summary(ekf: &[std::result::Result<EkfRun, String>]) -> Option<EkfSummary> {
    let ok = ekf_ok(ekf);
    if ok.is_empty() {
        return None;
    }
    Some(EkfSummary {
        runs: ekf.len(),
        attitude_after_20min_worst_deg: worst(ok.iter().map(|r| r.attitude_after_20min_deg)),
        bias_after_20min_worst_nt: worst(ok.iter().map(|r| r.bias_after_20min_nt)),
        bias_10min_after_step_worst_nt: worst(ok.iter().map(|r| r.bias_10min_after_step_nt)),
        filter_attitude_rms_mean_deg: ok.iter().map(|r| r.filter_attitude_rms_deg).sum::<f64>()
            / ok.len() as f64,
        smoother_attitude_rms_mean_deg: ok.iter().map(|r| r.smoother_attitude_rms_deg).sum::<f64>()
            / ok.len() as f64,
        smoother_better: ok
            .iter()
            .filter(|r| r.smoother_attitude_rms_deg < r.filter_attitude_rms_deg)
            .count(),
        ok: ok.len(),
    })
}
