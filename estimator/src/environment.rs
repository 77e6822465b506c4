//! The environment the attitude motion sees along the orbit: the geomagnetic field in orbital
//! axes, the orbital rate and the orbit radius, as functions of time since the pass start.
use crate::error::Result;
use crate::geomag::Coefficients;
use crate::orbit::{orbital_frame, orbital_rate_rad_s, teme_to_ecef_matrix, State, Tle};
use crate::time::{add_seconds, decimal_year, Epoch};
use nalgebra::{Matrix3, Vector3};

/// What the dynamics need at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvSample {
    /// Geomagnetic field in orbital axes [nT].
    pub b_orb_nt: Vector3<f64>,
    /// `|r × v|/|r|²` [rad/s].
    pub w_orb_rad_s: f64,
    /// Orbit radius [km].
    pub r_km: f64,
}

/// A source of [`EnvSample`]s at seconds from the pass start.
pub trait Environment {
    fn at(&self, t_s: f64) -> Result<EnvSample>;
}

/// No field, no orbital rotation and no gravity gradient: torque-free motion in an inertial
/// frame, for checks against closed-form solutions.
#[derive(Debug, Clone, Copy)]
pub struct TorqueFree;

impl Environment for TorqueFree {
    fn at(&self, _t_s: f64) -> Result<EnvSample> {
        Ok(EnvSample { b_orb_nt: Vector3::zeros(), w_orb_rad_s: 0.0, r_km: f64::INFINITY })
    }
}

/// The full model at every evaluation: SGP4 (TEME) → GMST rotation → IGRF-14 in Earth-fixed
/// axes → back to TEME → orbital axes. The Gauss coefficients are taken at the pass start: the
/// secular variation moves the field by at most ~0.02 nT in an hour.
#[derive(Debug, Clone)]
pub struct OrbitEnvironment {
    pub tle: Tle,
    pub start: Epoch,
    start_minutes: f64,
    coefficients: Coefficients,
}

/// Everything about the orbit at one instant, for outputs that need more than the dynamics.
#[derive(Debug, Clone)]
pub struct OrbitPoint {
    pub state_teme: State,
    /// TEME → orbital rotation (rows e1, e2, e3).
    pub teme_to_orbital: Matrix3<f64>,
    pub b_teme_nt: Vector3<f64>,
    pub sample: EnvSample,
}

impl OrbitEnvironment {
    pub fn new(tle: Tle, start: Epoch) -> Result<Self> {
        let coefficients = Coefficients::at(decimal_year(&start))?;
        let start_minutes = tle.minutes_since_epoch(&start);
        Ok(Self { tle, start, start_minutes, coefficients })
    }

    /// The orbit, frame and field `t_s` seconds after the pass start.
    pub fn point(&self, t_s: f64) -> Result<OrbitPoint> {
        let state_teme = self.tle.propagate_minutes(self.start_minutes + t_s / 60.0)?;
        let to_ecef = teme_to_ecef_matrix(&add_seconds(&self.start, t_s));
        let b_ecef = self.coefficients.field_ecef(&(to_ecef * state_teme.r_km))?;
        let b_teme_nt = to_ecef.transpose() * b_ecef;
        let teme_to_orbital = orbital_frame(&state_teme);
        let sample = EnvSample {
            b_orb_nt: teme_to_orbital * b_teme_nt,
            w_orb_rad_s: orbital_rate_rad_s(&state_teme),
            r_km: state_teme.r_km.norm(),
        };
        Ok(OrbitPoint { state_teme, teme_to_orbital, b_teme_nt, sample })
    }
}

impl Environment for OrbitEnvironment {
    fn at(&self, t_s: f64) -> Result<EnvSample> {
        Ok(self.point(t_s)?.sample)
    }
}
