//! Integration of `ẏ = f(t, y)` for fixed-size states, one output interval at a time.
//!
//! Gragg–Bulirsch–Stoer extrapolation, not RK4 with substeps nor DOPRI5: the attitude must stay
//! within 1e-9 over an hour at tumbling rates up to 10 deg/s with 1 Hz output and a dipole that
//! changes at every sample. Each 1 s interval is one smooth problem; extrapolating modified
//! midpoint sequences gives order 6–16 on it with 10–65 evaluations and an error estimate. An
//! adaptive DOPRI5 (order 5) needed 2–3× the evaluations for the same accuracy, and RK4 would
//! need a 0.02 s step at 10 deg/s.
use crate::error::{Error, Result};
use nalgebra::SVector;

/// Error tolerances: a component passes when `|err| ≤ abs + rel·|y|`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub abs: f64,
    pub rel: f64,
}

impl Tolerance {
    /// The truth-model setting: keeps the quaternion within 1e-9 (measured: ~1e-11) over an
    /// hour of tumbling at up to 10 deg/s.
    pub const TRUTH: Tolerance = Tolerance {
        abs: 1e-10,
        rel: 1e-10,
    };
}

/// Gragg–Bulirsch–Stoer extrapolation over one output interval at a time: modified-midpoint
/// sequences with `n = 2, 4, 6, …, 16` substeps, Aitken–Neville extrapolation in `h²`, order
/// raised until two successive orders agree to the tolerance (Hairer, Nørsett & Wanner,
/// *Solving ODEs I*, §II.9). On smooth attitude motion it reaches 1e-12 per second of a
/// 10 deg/s tumble with a few dozen evaluations, where DOPRI5 needs several times more.
#[derive(Debug, Clone)]
pub struct Extrapolation {
    pub tolerance: Tolerance,
    /// Only the first `controlled` components enter the error estimate (all when `None`), so
    /// that sensitivities integrated alongside a state ride along without setting the order.
    pub controlled: Option<usize>,
    /// Number of right-hand-side evaluations so far.
    pub evaluations: usize,
}

const KMAX: usize = 8;

impl Extrapolation {
    pub fn new(tolerance: Tolerance) -> Self {
        Self {
            tolerance,
            controlled: None,
            evaluations: 0,
        }
    }

    /// Integrates from `t0` to `t1`, splitting the interval in halves where the extrapolation
    /// does not converge by order 16.
    pub fn integrate<const N: usize, F>(
        &mut self,
        f: &mut F,
        t0: f64,
        t1: f64,
        y0: &SVector<f64, N>,
    ) -> Result<SVector<f64, N>>
    where
        F: FnMut(f64, &SVector<f64, N>) -> Result<SVector<f64, N>>,
    {
        let mut t = t0;
        let mut y = *y0;
        let mut h = t1 - t0;
        while t < t1 {
            h = h.min(t1 - t);
            match self.interval(f, t, h, &y)? {
                Some(next) => {
                    t = if t1 - (t + h) <= 1e-12 * (t1 - t0) {
                        t1
                    } else {
                        t + h
                    };
                    y = next;
                }
                None => {
                    h *= 0.5;
                    if h < 1e-9 * (t1 - t0) {
                        return Err(Error::StepTooSmall {
                            t_s: t,
                            step_s: h,
                            tolerance: self.tolerance.rel,
                        });
                    }
                }
            }
        }
        Ok(y)
    }

    fn interval<const N: usize, F>(
        &mut self,
        f: &mut F,
        t0: f64,
        big_h: f64,
        y0: &SVector<f64, N>,
    ) -> Result<Option<SVector<f64, N>>>
    where
        F: FnMut(f64, &SVector<f64, N>) -> Result<SVector<f64, N>>,
    {
        let f0 = f(t0, y0)?;
        self.evaluations += 1;
        let controlled = self.controlled.unwrap_or(N).min(N);
        // Aitken–Neville needs only the previous row of the tableau. The rows trade places by
        // reference (they are up to 8 states of 91 entries: swapping them moved 12 kB a row).
        let mut tableau: [[SVector<f64, N>; KMAX]; 2] = [[SVector::zeros(); KMAX]; 2];
        let [prev, row] = &mut tableau;
        let (mut prev, mut row) = (prev, row);
        for j in 0..KMAX {
            let n = 2 * (j + 1);
            let h = big_h / n as f64;
            // The midpoint sequence in place: `z₋ ← z₋ + 2h·f(z)`, then the two change roles.
            let mut z = [*y0, y0 + f0 * h];
            let mut cur = 1;
            let two_h = 2.0 * h;
            for m in 1..n {
                let d = f(t0 + m as f64 * h, &z[cur])?;
                for (zp, di) in z[1 - cur].iter_mut().zip(d.iter()) {
                    *zp += *di * two_h;
                }
                cur = 1 - cur;
            }
            self.evaluations += n - 1;
            row[0] = z[cur];
            for k in 1..=j {
                let ratio = (n as f64 / (2 * (j - k + 1)) as f64).powi(2);
                row[k] = row[k - 1] + (row[k - 1] - prev[k - 1]) / (ratio - 1.0);
            }
            if j >= 2 {
                let (best, lower) = (&row[j], &row[j - 1]);
                let mut sum = 0.0;
                for i in 0..controlled {
                    let scale =
                        self.tolerance.abs + self.tolerance.rel * y0[i].abs().max(best[i].abs());
                    sum += ((best[i] - lower[i]) / scale).powi(2);
                }
                if (sum / controlled as f64).sqrt() <= 1.0 {
                    return Ok(Some(*best));
                }
            }
            std::mem::swap(&mut prev, &mut row);
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn extrapolation_solves_the_oscillator() {
        let mut f = |_t: f64, y: &Vector2<f64>| Ok(Vector2::new(y[1], -y[0]));
        let mut ode = Extrapolation::new(Tolerance {
            abs: 1e-13,
            rel: 1e-13,
        });
        let mut y = Vector2::new(1.0, 0.0);
        for i in 0..100 {
            y = ode.integrate(&mut f, i as f64, i as f64 + 1.0, &y).unwrap();
        }
        assert!(
            (y[0] - 100f64.cos()).abs() < 1e-10 && (y[1] + 100f64.sin()).abs() < 1e-10,
            "{y}"
        );
    }
}
