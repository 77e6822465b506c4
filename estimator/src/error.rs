//! The one error type of the estimator crate. Variants carry the numbers that explain them.
use thiserror::Error;

/// Everything the physics and estimation core can refuse or fail at.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    #[error("time `{input}` is not an RFC 3339 UTC timestamp: {reason}")]
    BadTime { input: String, reason: String },
    #[error(
        "IGRF-14 is defined for {first}..{last}; {decimal_year:.4} is outside (no extrapolation)"
    )]
    DateOutOfRange {
        decimal_year: f64,
        first: f64,
        last: f64,
    },
    #[error("position radius {radius_km} km is not a valid point for the field model")]
    BadPosition { radius_km: f64 },
    #[error("TLE line {line}, columns {first_col}-{last_col} ({field}): {reason}")]
    BadTle {
        line: u8,
        first_col: usize,
        last_col: usize,
        field: &'static str,
        reason: String,
    },
    #[error("TLE: {reason}")]
    BadTleText { reason: String },
    #[error("SGP4 failed {minutes_since_epoch:.3} min after the TLE epoch: {reason}")]
    Propagation {
        minutes_since_epoch: f64,
        reason: String,
    },
    #[error("inertia tensor is not symmetric positive definite (smallest eigenvalue {min_eigenvalue_kgm2:e} kg·m²)")]
    BadInertia { min_eigenvalue_kgm2: f64 },
    #[error("integrator step fell to {step_s:e} s at t = {t_s} s (tolerance {tolerance:e})")]
    StepTooSmall {
        t_s: f64,
        step_s: f64,
        tolerance: f64,
    },
    #[error("t = {t_s} s is outside the tabulated environment [{first_s}, {last_s}] s")]
    OutsideEnvironment { t_s: f64, first_s: f64, last_s: f64 },
    #[error("did not converge after {iterations} iterations ({termination}), residual RMS {rms_nt:.1} nT")]
    NotConverged {
        iterations: usize,
        rms_nt: f64,
        termination: &'static str,
    },
    #[error("{what} is not observable from this pass: {reason}")]
    NotObservable { what: &'static str, reason: String },
    #[error("too few usable samples: {usable} of {total}, at least {needed} needed")]
    TooFewSamples {
        usable: usize,
        total: usize,
        needed: usize,
    },
    #[error("stopped by the caller after the {stage} stage")]
    Stopped { stage: &'static str },
    #[error("scenario key `{key}`: {reason}")]
    BadScenario { key: &'static str, reason: String },
    #[error("telemetry row {row}, column `{column}`: {reason}")]
    BadTelemetry {
        row: usize,
        column: String,
        reason: String,
    },
}

pub type Result<T> = std::result::Result<T, Error>;
