//! The gain design for a satellite over a TLE's orbit: the adapter that the API (from a run's
//! residual bias σ) and the CLI (from flags) share.
use estimator::control::{design_gains, DesignSpec, GainFigures};
use estimator::environment::{
    Environment, OrbitEnvironment, SampledEnvironment, DEFAULT_TABLE_STEP_S,
};
use estimator::orbit::Tle;
use estimator::pipeline::Satellite;

/// Margin of the environment table past the simulated span [s].
const TABLE_MARGIN_S: f64 = 10.0;

/// The design spec of a satellite (its inertia, magnetorquer limit and magnetometer noise).
pub fn spec(sat: &Satellite) -> DesignSpec {
    let mut spec = DesignSpec::new(
        nalgebra::Matrix3::from_fn(|i, j| sat.inertia_kgm2[i][j]),
        sat.dipole_max_am2,
    );
    spec.mag_noise_nt = sat.mag_noise_nt;
    spec
}

/// Runs the design from `start` over the TLE's orbit: the best gains and the whole sweep
/// (CPU work of seconds: call it off the async runtime).
pub fn design(
    tle: Tle,
    start: chrono::DateTime<chrono::Utc>,
    spec: &DesignSpec,
) -> estimator::Result<(GainFigures, Vec<GainFigures>)> {
    let (table, w) = orbit_table(tle, start, spec)?;
    design_gains(&table, w, spec)
}

/// The design's proposal and, for the gains on board `(k_ω, k_a)`, the same closed-loop
/// figures for those, over one orbit table (CPU work of seconds: call it off the runtime).
pub fn design_and_compare(
    tle: Tle,
    start: chrono::DateTime<chrono::Utc>,
    spec: &DesignSpec,
    onboard: Option<(f64, f64)>,
) -> estimator::Result<(GainFigures, Option<GainFigures>)> {
    let (table, w) = orbit_table(tle, start, spec)?;
    let (proposal, _) = design_gains(&table, w, spec)?;
    let onboard = onboard
        .map(|(k_omega, k_a)| {
            let mut one = spec.clone();
            one.k_omega_grid = vec![k_omega];
            one.k_a_grid = vec![k_a];
            design_gains(&table, w, &one).map(|(figures, _)| figures)
        })
        .transpose()?;
    Ok((proposal, onboard))
}

/// The environment over the design's span, tabulated, and the orbit rate [rad/s].
fn orbit_table(
    tle: Tle,
    start: chrono::DateTime<chrono::Utc>,
    spec: &DesignSpec,
) -> estimator::Result<(SampledEnvironment, f64)> {
    let env = OrbitEnvironment::new(tle, start)?;
    let table =
        SampledEnvironment::new(&env, spec.duration_s + TABLE_MARGIN_S, DEFAULT_TABLE_STEP_S)?;
    let w = Environment::at(&env, 0.0)?.w_orb_rad_s;
    Ok((table, w))
}
