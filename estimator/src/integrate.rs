//! Adaptive Dormand–Prince 5(4) integration of `ẏ = f(t, y)` for fixed-size states.
//!
//! Why this and not RK4 with substeps: the attitude must stay within 1e-9 over an hour for
//! tumbling rates from 0.1 to 10 deg/s. A fixed RK4 step small enough for 10 deg/s (≈ 0.02 s)
//! wastes thousands of steps on slow passes, while the error-controlled DOPRI5 sizes its step to
//! the motion and reports when it cannot meet the tolerance.
//!
//! Reference: Dormand & Prince (1980), *A family of embedded Runge–Kutta formulae*, J. Comput.
//! Appl. Math. 6(1); Hairer, Nørsett & Wanner, *Solving ODEs I*, §II.4–5 (step-size control).
use crate::error::{Error, Result};
use nalgebra::SVector;

const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
];
/// Fifth-order weights (equal to the last row of `A`: first same as last).
const B5: [f64; 7] = [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0, 0.0];
/// Embedded fourth-order weights.
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// Error tolerances: a component passes when `|err| ≤ abs + rel·|y|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub abs: f64,
    pub rel: f64,
}

impl Tolerance {
    /// The truth-model setting: 1e-9 over an hour of tumbling needs about 1e-12 per step.
    pub const TRUTH: Tolerance = Tolerance { abs: 1e-13, rel: 1e-13 };
}

/// An integrator that keeps its step size from one call to the next, so that stepping sample
/// by sample costs no restarts.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    pub tolerance: Tolerance,
    step_s: f64,
    /// Number of right-hand-side evaluations so far.
    pub evaluations: usize,
}

impl Dopri5 {
    pub fn new(tolerance: Tolerance, first_step_s: f64) -> Self {
        Self { tolerance, step_s: first_step_s, evaluations: 0 }
    }

    /// Integrates from `t0` to `t1` (> `t0`), landing exactly on `t1`.
    pub fn integrate<const N: usize, F>(&mut self, f: &mut F, t0: f64, t1: f64, y0: &SVector<f64, N>) -> Result<SVector<f64, N>>
    where
        F: FnMut(f64, &SVector<f64, N>) -> Result<SVector<f64, N>>,
    {
        let mut t = t0;
        let mut y = *y0;
        let mut k = [SVector::<f64, N>::zeros(); 7];
        k[0] = f(t, &y)?;
        self.evaluations += 1;
        let span = t1 - t0;
        while t < t1 {
            let mut h = self.step_s.min(t1 - t);
            // Avoid a sliver of a last step.
            if t + h < t1 && t1 - (t + h) < 1e-3 * h {
                h = t1 - t;
            }
            for s in 1..7 {
                let mut ys = y;
                for (j, kj) in k.iter().enumerate().take(s) {
                    if A[s][j] != 0.0 {
                        ys += kj * (h * A[s][j]);
                    }
                }
                k[s] = f(t + C[s] * h, &ys)?;
            }
            self.evaluations += 6;
            let mut y5 = y;
            let mut err = SVector::<f64, N>::zeros();
            for s in 0..7 {
                y5 += k[s] * (h * B5[s]);
                err += k[s] * (h * (B5[s] - B4[s]));
            }
            let mut sum = 0.0;
            for i in 0..N {
                let scale = self.tolerance.abs + self.tolerance.rel * y[i].abs().max(y5[i].abs());
                sum += (err[i] / scale).powi(2);
            }
            let norm = (sum / N as f64).sqrt();
            // Step-size controller with safety factor 0.9 and growth limits (Hairer §II.4).
            let factor = if norm == 0.0 { 5.0 } else { (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0) };
            if norm <= 1.0 {
                t = if (t1 - (t + h)).abs() <= 1e-12 * span.abs().max(1.0) { t1 } else { t + h };
                y = y5;
                k[0] = k[6]; // first same as last
                self.step_s = h * factor;
            } else {
                self.step_s = h * factor.min(1.0);
            }
            if self.step_s < 1e-9 * span.abs().max(1e-3) {
                return Err(Error::StepTooSmall { t_s: t, step_s: self.step_s, tolerance: self.tolerance.rel });
            }
        }
        Ok(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn tableau_satisfies_order_conditions() {
        for s in 0..7 {
            let row: f64 = A[s].iter().sum();
            assert!((row - C[s]).abs() < 1e-14, "row {s}");
        }
        for b in [B5, B4] {
            assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            let bc: f64 = b.iter().zip(C).map(|(b, c)| b * c).sum();
            let bc2: f64 = b.iter().zip(C).map(|(b, c)| b * c * c).sum();
            let bc3: f64 = b.iter().zip(C).map(|(b, c)| b * c * c * c).sum();
            assert!((bc - 0.5).abs() < 1e-14 && (bc2 - 1.0 / 3.0).abs() < 1e-14 && (bc3 - 0.25).abs() < 1e-14);
        }
        let bc4: f64 = B5.iter().zip(C).map(|(b, c)| b * c.powi(4)).sum();
        assert!((bc4 - 0.2).abs() < 1e-14);
    }

    #[test]
    fn harmonic_oscillator_to_tolerance() {
        // y'' = −y: exact y = cos t.
        let mut f = |_t: f64, y: &Vector2<f64>| Ok(Vector2::new(y[1], -y[0]));
        let mut ode = Dopri5::new(Tolerance { abs: 1e-12, rel: 1e-12 }, 0.1);
        let mut y = Vector2::new(1.0, 0.0);
        for i in 0..100 {
            y = ode.integrate(&mut f, i as f64, i as f64 + 1.0, &y).unwrap();
        }
        assert!((y[0] - 100f64.cos()).abs() < 1e-9 && (y[1] + 100f64.sin()).abs() < 1e-9, "{y}");
    }
}
