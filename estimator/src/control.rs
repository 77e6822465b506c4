//! The three-axis magnetic control law of the seed (`CONVENTIONS.md`, Control).
use crate::attitude::attitude_matrix;
use crate::attitude::Quat;
use nalgebra::{Matrix3, Vector3};

/// Gains of `m = −k_ω·(B × ω) − k_a·(B × S)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// `k_ω` [A·m²·s/T].
    pub k_omega: f64,
    /// `k_a` [A·m²/T].
    pub k_a: f64,
}

/// `S = [A23 − A32, A31 − A13, A12 − A21]` (1-based) of the attitude relative to the orbital
/// frame: `S = 4·q4·q` for `A(q)`, zero at the target attitude, so `−k_a·B×S` is a restoring term.
pub fn attitude_error_vector(a: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        a[(1, 2)] - a[(2, 1)],
        a[(2, 0)] - a[(0, 2)],
        a[(0, 1)] - a[(1, 0)],
    )
}

/// The commanded dipole [A·m²]: `m = −k_ω·(B × ω) − k_a·(B × S)`, `B` the bias-corrected field in
/// body axes [T], `ω` the rate relative to the orbital frame [rad/s], then saturated by
/// [`saturate`] at `m_max`.
pub fn control_dipole(
    gains: &Gains,
    b_body_t: &Vector3<f64>,
    omega_rel_rad_s: &Vector3<f64>,
    q: &Quat,
    dipole_max_am2: f64,
) -> Vector3<f64> {
    let s = attitude_error_vector(&attitude_matrix(q));
    let m = -b_body_t.cross(omega_rel_rad_s) * gains.k_omega - b_body_t.cross(&s) * gains.k_a;
    saturate(&m, dipole_max_am2)
}

/// Where a component exceeds `m_max`, the whole vector is scaled by `m_max / max|mᵢ|`, keeping
/// its direction.
pub fn saturate(m: &Vector3<f64>, dipole_max_am2: f64) -> Vector3<f64> {
    let peak = m.amax();
    if peak > dipole_max_am2 {
        m * (dipole_max_am2 / peak)
    } else {
        *m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saturation_keeps_direction_and_s_vanishes_at_target() {
        let m = saturate(&Vector3::new(0.3, -0.1, 0.05), 0.1);
        assert!((m - Vector3::new(0.1, -0.1 / 3.0, 0.05 / 3.0)).norm() < 1e-15);
        assert_eq!(
            saturate(&Vector3::new(0.01, 0.0, 0.0), 0.1),
            Vector3::new(0.01, 0.0, 0.0)
        );
        let q = Quat::new(0.0, 0.0, 0.0, 1.0);
        assert_eq!(
            attitude_error_vector(&attitude_matrix(&q)),
            Vector3::zeros()
        );
        let q = Quat::new(0.1, -0.2, 0.3, 0.927).normalize();
        assert!(
            (attitude_error_vector(&attitude_matrix(&q)) - q.xyz() * (4.0 * q.w)).norm() < 1e-14
        );
    }

    #[test]
    fn damping_term_removes_energy() {
        // With k_a = 0 the torque m × B = −k_ω (B × ω) × B has a non-positive power m×B·ω.
        let g = Gains {
            k_omega: 1e4,
            k_a: 0.0,
        };
        let b = Vector3::new(2e-5, -1e-5, 3e-5);
        let w = Vector3::new(0.05, 0.02, -0.04);
        let m = control_dipole(&g, &b, &w, &Quat::new(0.0, 0.0, 0.0, 1.0), 1.0);
        assert!(m.cross(&b).dot(&w) < 0.0);
    }
}
