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
        Ok(EnvSample {
            b_orb_nt: Vector3::zeros(),
            w_orb_rad_s: 0.0,
            r_km: f64::INFINITY,
        })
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
        Ok(Self {
            tle,
            start,
            start_minutes,
            coefficients,
        })
    }

    /// The orbit, frame and field `t_s` seconds after the pass start.
    pub fn point(&self, t_s: f64) -> Result<OrbitPoint> {
        let state_teme = self
            .tle
            .propagate_minutes(self.start_minutes + t_s / 60.0)?;
        let to_ecef = teme_to_ecef_matrix(&add_seconds(&self.start, t_s));
        let b_ecef = self.coefficients.field_ecef(&(to_ecef * state_teme.r_km))?;
        let b_teme_nt = to_ecef.transpose() * b_ecef;
        let teme_to_orbital = orbital_frame(&state_teme);
        let sample = EnvSample {
            b_orb_nt: teme_to_orbital * b_teme_nt,
            w_orb_rad_s: orbital_rate_rad_s(&state_teme),
            r_km: state_teme.r_km.norm(),
        };
        Ok(OrbitPoint {
            state_teme,
            teme_to_orbital,
            b_teme_nt,
            sample,
        })
    }
}

impl Environment for OrbitEnvironment {
    fn at(&self, t_s: f64) -> Result<EnvSample> {
        Ok(self.point(t_s)?.sample)
    }
}

/// An environment tabulated at a fixed step and interpolated by cubic Hermite polynomials with
/// fourth-order central-difference slopes (interpolation error `O(h⁴)`: below 0.01 nT at the
/// default 5 s step on a LEO pass). It makes one propagation of the motion cost nanoseconds per
/// evaluation instead of an SGP4 and IGRF evaluation each.
#[derive(Debug, Clone)]
pub struct SampledEnvironment {
    step_s: f64,
    inv_step: f64,
    /// Time of node 0 [s from the pass start]; two nodes of padding precede `t = 0`.
    first_s: f64,
    /// Per interval and channel (b_orb x, y, z [nT], w_orb [rad/s], r [km]): the cubic's
    /// coefficients in `u ∈ [0, 1]`, constant term first.
    cubics: Vec<[[f64; 4]; 5]>,
}

/// Default tabulation step [s].
pub const DEFAULT_TABLE_STEP_S: f64 = 5.0;

impl SampledEnvironment {
    /// Tabulates `source` over `[0, duration_s]` (with two padding nodes at each end).
    pub fn new<E: Environment>(source: &E, duration_s: f64, step_s: f64) -> Result<Self> {
        let n = (duration_s / step_s).ceil() as usize + 5;
        let first_s = -2.0 * step_s;
        let mut values = Vec::with_capacity(n);
        for i in 0..n {
            let e = source.at(first_s + i as f64 * step_s)?;
            values.push([
                e.b_orb_nt.x,
                e.b_orb_nt.y,
                e.b_orb_nt.z,
                e.w_orb_rad_s,
                e.r_km,
            ]);
        }
        // Slopes per node, times the step (so that they are in units of the value per u).
        let slope = |i: usize, c: usize| -> f64 {
            let v = |k: usize| values[k][c];
            if i >= 2 && i + 2 < n {
                (v(i - 2) - 8.0 * v(i - 1) + 8.0 * v(i + 1) - v(i + 2)) / 12.0
            } else if i >= 1 && i + 1 < n {
                (v(i + 1) - v(i - 1)) / 2.0
            } else if i == 0 {
                v(1) - v(0)
            } else {
                v(i) - v(i - 1)
            }
        };
        let cubics = (0..n - 1)
            .map(|i| {
                let mut out = [[0.0; 4]; 5];
                for (c, poly) in out.iter_mut().enumerate() {
                    let (p0, p1, m0, m1) =
                        (values[i][c], values[i + 1][c], slope(i, c), slope(i + 1, c));
                    *poly = [
                        p0,
                        m0,
                        3.0 * (p1 - p0) - 2.0 * m0 - m1,
                        2.0 * (p0 - p1) + m0 + m1,
                    ];
                }
                out
            })
            .collect();
        Ok(Self {
            step_s,
            inv_step: 1.0 / step_s,
            first_s,
            cubics,
        })
    }
}

impl Environment for SampledEnvironment {
    #[inline]
    fn at(&self, t_s: f64) -> Result<EnvSample> {
        let x = (t_s - self.first_s) * self.inv_step;
        let intervals = self.cubics.len();
        if !(x >= 0.0 && x <= intervals as f64) {
            let last_s = self.first_s + intervals as f64 * self.step_s;
            return Err(crate::Error::OutsideEnvironment {
                t_s,
                first_s: self.first_s,
                last_s,
            });
        }
        let i = (x as usize).min(intervals - 1);
        let u = x - i as f64;
        let p = &self.cubics[i];
        let f = |c: usize| p[c][0] + u * (p[c][1] + u * (p[c][2] + u * p[c][3]));
        Ok(EnvSample {
            b_orb_nt: Vector3::new(f(0), f(1), f(2)),
            w_orb_rad_s: f(3),
            r_km: f(4),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::parse_utc;

    #[test]
    fn sampled_environment_matches_the_full_model() {
        let tle = Tle::parse("1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869").unwrap();
        let full = OrbitEnvironment::new(tle, parse_utc("2019-10-24T18:30:00Z").unwrap()).unwrap();
        let table = SampledEnvironment::new(&full, 3600.0, DEFAULT_TABLE_STEP_S).unwrap();
        let mut worst: f64 = 0.0;
        for k in 0..=7200 {
            let t = k as f64 * 0.5 + 0.123 * (k % 2) as f64;
            let t = t.min(3600.0);
            let (a, b) = (full.at(t).unwrap(), table.at(t).unwrap());
            worst = worst.max((a.b_orb_nt - b.b_orb_nt).amax());
            assert!(
                (a.w_orb_rad_s - b.w_orb_rad_s).abs() < 1e-12 && (a.r_km - b.r_km).abs() < 1e-6
            );
        }
        assert!(worst < 0.01, "interpolation error {worst} nT");
        for t in [-11.0, 3611.0] {
            assert!(
                matches!(table.at(t), Err(crate::Error::OutsideEnvironment { t_s, .. }) if t_s == t),
                "t = {t} s"
            );
        }
    }
}
