//! IGRF-14 main-field synthesis to degree 13.
//!
//! Coefficients come from the committed `data/IGRF14.shc` (IAGA V-MOD), compiled into constants
//! by `build.rs`. Between the 5-year epochs the Gauss coefficients are interpolated linearly in
//! decimal year; the 2030 column already holds the 2025 values advanced by the secular variation,
//! so 2025–2030 is the published linear SV. Dates outside 1900–2030 are refused.
//!
//! Reference: Alken et al. (2021), *International Geomagnetic Reference Field: the thirteenth
//! generation*, Earth Planets Space 73:49, eqs. (1)–(3); Winch et al. (2005) for the Schmidt
//! semi-normalised Legendre recursions.
use crate::error::{Error, Result};
use nalgebra::{Matrix3, Vector3};

mod coefficients {
    include!(concat!(env!("OUT_DIR"), "/igrf14_coefficients.rs"));
}

/// Highest degree of IGRF-14.
pub const MAX_DEGREE: usize = 13;
/// Number of (n, m) pairs for n = 1..=13, m = 0..=n.
const N_COEFF: usize = MAX_DEGREE * (MAX_DEGREE + 3) / 2;
/// Geomagnetic reference radius [km].
pub const REFERENCE_RADIUS_KM: f64 = 6371.2;
/// WGS-84 equatorial radius [km].
pub const WGS84_A_KM: f64 = 6378.137;
/// WGS-84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;

/// First and last epoch [decimal years] for which the model is defined.
pub fn validity() -> (f64, f64) {
    let e = &coefficients::EPOCHS;
    (e[0], e[e.len() - 1])
}

#[inline]
fn index(n: usize, m: usize) -> usize {
    n * (n + 1) / 2 + m - 1
}

/// The Gauss coefficients at one instant [nT].
#[derive(Debug, Clone)]
pub struct Coefficients {
    g_nt: [f64; N_COEFF],
    h_nt: [f64; N_COEFF],
}

impl Coefficients {
    /// Coefficients at `decimal_year`, linearly interpolated between the bracketing epochs:
    /// `g(t) = g(T_i) + (t − T_i)/(T_{i+1} − T_i)·(g(T_{i+1}) − g(T_i))`.
    pub fn at(decimal_year: f64) -> Result<Self> {
        let epochs = &coefficients::EPOCHS;
        let (first, last) = validity();
        if !(first..=last).contains(&decimal_year) {
            return Err(Error::DateOutOfRange {
                decimal_year,
                first,
                last,
            });
        }
        let i = epochs
            .windows(2)
            .position(|w| decimal_year < w[1])
            .unwrap_or(epochs.len() - 2);
        let frac = (decimal_year - epochs[i]) / (epochs[i + 1] - epochs[i]);
        let lerp = |a: &[f64; N_COEFF], b: &[f64; N_COEFF]| {
            let mut out = [0.0; N_COEFF];
            for k in 0..N_COEFF {
                out[k] = a[k] + frac * (b[k] - a[k]);
            }
            out
        };
        Ok(Self {
            g_nt: lerp(&coefficients::G_NT[i], &coefficients::G_NT[i + 1]),
            h_nt: lerp(&coefficients::H_NT[i], &coefficients::H_NT[i + 1]),
        })
    }

    /// Field at a geocentric point: radius [km], colatitude θ [rad], east longitude φ [rad].
    ///
    /// `B = −∇V`, `V = a Σₙ (a/r)ⁿ⁺¹ Σₘ (gₙᵐ cos mφ + hₙᵐ sin mφ) Pₙᵐ(cos θ)` (Alken et al. 2021,
    /// eq. 1), with Schmidt semi-normalised `Pₙᵐ`. On the polar axis, where east is undefined,
    /// θ is moved 1e-9 rad (6 µm) off it.
    pub fn field_geocentric(
        &self,
        radius_km: f64,
        colat_rad: f64,
        lon_rad: f64,
    ) -> Result<SphericalField> {
        if !(radius_km.is_finite()
            && radius_km > 1.0
            && colat_rad.is_finite()
            && lon_rad.is_finite())
        {
            return Err(Error::BadPosition { radius_km });
        }
        let theta = colat_rad.clamp(1e-9, std::f64::consts::PI - 1e-9);
        let (s, c) = theta.sin_cos();
        // Legendre functions and their θ-derivatives, triangular storage incl. n = 0.
        const NT: usize = (MAX_DEGREE + 1) * (MAX_DEGREE + 2) / 2;
        let mut p = [0.0; NT];
        let mut dp = [0.0; NT];
        let tri = |n: usize, m: usize| n * (n + 1) / 2 + m;
        p[0] = 1.0;
        p[tri(1, 0)] = c;
        dp[tri(1, 0)] = -s;
        p[tri(1, 1)] = s;
        dp[tri(1, 1)] = c;
        for n in 2..=MAX_DEGREE {
            let nf = n as f64;
            for m in 0..n {
                let mf = m as f64;
                let k1 = (nf * nf - mf * mf).sqrt();
                let k2 = ((nf - 1.0) * (nf - 1.0) - mf * mf).max(0.0).sqrt();
                let (p2, dp2) = if m + 2 <= n {
                    (p[tri(n - 2, m)], dp[tri(n - 2, m)])
                } else {
                    (0.0, 0.0)
                };
                let (p1, dp1) = (p[tri(n - 1, m)], dp[tri(n - 1, m)]);
                p[tri(n, m)] = ((2.0 * nf - 1.0) * c * p1 - k2 * p2) / k1;
                dp[tri(n, m)] = ((2.0 * nf - 1.0) * (c * dp1 - s * p1) - k2 * dp2) / k1;
            }
            let kd = ((2.0 * nf - 1.0) / (2.0 * nf)).sqrt();
            let (pd, dpd) = (p[tri(n - 1, n - 1)], dp[tri(n - 1, n - 1)]);
            p[tri(n, n)] = kd * s * pd;
            dp[tri(n, n)] = kd * (c * pd + s * dpd);
        }
        let mut cos_m = [0.0; MAX_DEGREE + 1];
        let mut sin_m = [0.0; MAX_DEGREE + 1];
        let (sp, cp) = lon_rad.sin_cos();
        cos_m[0] = 1.0;
        for m in 1..=MAX_DEGREE {
            cos_m[m] = cos_m[m - 1] * cp - sin_m[m - 1] * sp;
            sin_m[m] = sin_m[m - 1] * cp + cos_m[m - 1] * sp;
        }
        let ratio = REFERENCE_RADIUS_KM / radius_km;
        let mut rn = ratio * ratio; // (a/r)^(n+2) for n = 0
        let (mut br, mut bt, mut bp) = (0.0, 0.0, 0.0);
        for n in 1..=MAX_DEGREE {
            rn *= ratio;
            let (mut sr, mut st, mut sph) = (0.0, 0.0, 0.0);
            for m in 0..=n {
                let k = index(n, m);
                let (g, h) = (self.g_nt[k], self.h_nt[k]);
                let term = g * cos_m[m] + h * sin_m[m];
                sr += term * p[tri(n, m)];
                st += term * dp[tri(n, m)];
                sph += m as f64 * (g * sin_m[m] - h * cos_m[m]) * p[tri(n, m)];
            }
            br += (n as f64 + 1.0) * rn * sr;
            bt -= rn * st;
            bp += rn * sph;
        }
        Ok(SphericalField {
            b_r_nt: br,
            b_theta_nt: bt,
            b_phi_nt: bp / s,
        })
    }

    /// Field at a WGS-84 geodetic point (latitude, east longitude [rad], height [km]), in
    /// geodetic north/east/down: the geocentric vector rotated about east by the difference
    /// between geodetic and geocentric latitude (as IAGA's `igrf14syn`).
    pub fn field_geodetic(&self, lat_rad: f64, lon_rad: f64, alt_km: f64) -> Result<FieldNed> {
        let (radius_km, lat_gc) = geodetic_to_geocentric(lat_rad, alt_km);
        let f = self.field_geocentric(radius_km, std::f64::consts::FRAC_PI_2 - lat_gc, lon_rad)?;
        let gc = f.ned();
        let (sd, cd) = (lat_rad - lat_gc).sin_cos();
        Ok(FieldNed {
            north_nt: gc.north_nt * cd + gc.down_nt * sd,
            east_nt: gc.east_nt,
            down_nt: gc.down_nt * cd - gc.north_nt * sd,
        })
    }

    /// Field vector [nT] in Earth-fixed axes at an Earth-fixed position [km].
    pub fn field_ecef(&self, r_ecef_km: &Vector3<f64>) -> Result<Vector3<f64>> {
        let radius_km = r_ecef_km.norm();
        let colat = (r_ecef_km.z / radius_km).clamp(-1.0, 1.0).acos();
        let lon = r_ecef_km.y.atan2(r_ecef_km.x);
        let f = self.field_geocentric(radius_km, colat, lon)?;
        Ok(spherical_to_ecef(colat, lon) * Vector3::new(f.b_r_nt, f.b_theta_nt, f.b_phi_nt))
    }
}

/// The field in the local geocentric spherical basis (r̂, θ̂ southward, φ̂ eastward) [nT].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SphericalField {
    pub b_r_nt: f64,
    pub b_theta_nt: f64,
    pub b_phi_nt: f64,
}

impl SphericalField {
    /// North = −B_θ, east = B_φ, down = −B_r (geocentric).
    pub fn ned(&self) -> FieldNed {
        FieldNed {
            north_nt: -self.b_theta_nt,
            east_nt: self.b_phi_nt,
            down_nt: -self.b_r_nt,
        }
    }
}

/// A field vector in local north/east/down [nT].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FieldNed {
    pub north_nt: f64,
    pub east_nt: f64,
    pub down_nt: f64,
}

impl FieldNed {
    pub fn total_nt(&self) -> f64 {
        (self.north_nt.powi(2) + self.east_nt.powi(2) + self.down_nt.powi(2)).sqrt()
    }
}

/// Columns are r̂, θ̂, φ̂ expressed in Earth-fixed axes, so `v_E = M·[v_r, v_θ, v_φ]`.
fn spherical_to_ecef(colat_rad: f64, lon_rad: f64) -> Matrix3<f64> {
    let (st, ct) = colat_rad.sin_cos();
    let (sp, cp) = lon_rad.sin_cos();
    Matrix3::new(st * cp, ct * cp, -sp, st * sp, ct * sp, cp, ct, -st, 0.0)
}

/// WGS-84 geodetic latitude and height [km] → geocentric radius [km] and geocentric latitude
/// [rad] (Vallado, eq. 3-7: `ρ = (N + h) cos φ`, `z = (N(1 − e²) + h) sin φ`).
pub fn geodetic_to_geocentric(lat_rad: f64, alt_km: f64) -> (f64, f64) {
    let e2 = WGS84_F * (2.0 - WGS84_F);
    let (sl, cl) = lat_rad.sin_cos();
    let n = WGS84_A_KM / (1.0 - e2 * sl * sl).sqrt();
    let rho = (n + alt_km) * cl;
    let z = (n * (1.0 - e2) + alt_km) * sl;
    ((rho * rho + z * z).sqrt(), z.atan2(rho))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dipole_term_dominates_and_dates_are_bounded() {
        let c = Coefficients::at(2020.0).unwrap();
        // g10 = -29404.8 nT at 2020 (DGRF 2020): the equatorial field at r = a is about |g10|.
        let f = c
            .field_geocentric(REFERENCE_RADIUS_KM, std::f64::consts::FRAC_PI_2, 0.0)
            .unwrap();
        assert!(f.ned().north_nt > 20_000.0 && f.ned().total_nt() < 45_000.0);
        assert!(matches!(
            Coefficients::at(1899.99),
            Err(Error::DateOutOfRange { .. })
        ));
        assert!(matches!(
            Coefficients::at(2030.01),
            Err(Error::DateOutOfRange { .. })
        ));
        assert!(Coefficients::at(2030.0).is_ok() && Coefficients::at(1900.0).is_ok());
        assert!(matches!(
            c.field_geocentric(0.0, 1.0, 0.0),
            Err(Error::BadPosition { .. })
        ));
    }

    #[test]
    fn ecef_vector_matches_ned_components() {
        let c = Coefficients::at(2019.8).unwrap();
        let (colat, lon, r) = (0.7_f64, 1.1_f64, 6800.0);
        let pos = Vector3::new(
            r * colat.sin() * lon.cos(),
            r * colat.sin() * lon.sin(),
            r * colat.cos(),
        );
        let b = c.field_ecef(&pos).unwrap();
        let f = c.field_geocentric(r, colat, lon).unwrap();
        let up = pos / r;
        assert!((b.dot(&up) - f.b_r_nt).abs() < 1e-6);
        assert!((b.norm() - f.ned().total_nt()).abs() < 1e-6);
    }
}
