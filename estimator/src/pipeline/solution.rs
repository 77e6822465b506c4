//! One chain's solution as the report and the consistency check read it: the process's output,
//! borrowed, before anything is converted into the result document.
use crate::calibration::Calibration;
use crate::ekf::Output;
use crate::reconstruction::{BatchResult, Pass};
use crate::time::{add_seconds, format_utc};
use nalgebra::{Matrix3, Vector3};

pub(super) fn a3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

pub(super) fn m3(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [
        [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
        [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
        [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
    ]
}

/// One chain's results, as the report reads them (borrowed, so that a test can swap the batch
/// or a filter's output for an edited one).
#[derive(Clone, Copy)]
pub(super) struct Solution<'a> {
    pub pass: &'a Pass,
    /// `I + D` of the applied scale correction (identity when none): biases estimated on the
    /// corrected pass are `(I + D)⁻¹·ΔB`, so `m·b` is in the raw magnetometer frame.
    pub m: &'a Matrix3<f64>,
    pub cal: &'a Calibration,
    pub full: Option<&'a Calibration>,
    pub scale_applied: bool,
    pub batch: &'a BatchResult,
    /// The gyro bias and its 1σ [deg/s].
    pub gyro: Option<(Vector3<f64>, Vector3<f64>)>,
    pub ekf: &'a Output,
    pub ekf_gyro: Option<&'a Output>,
    pub calibration_outliers: &'a [usize],
    pub mag_noise_nt: f64,
}

impl Solution<'_> {
    /// The UTC time of sample `k`.
    pub(super) fn time_of(&self, k: usize) -> String {
        time_of(self.pass, k)
    }

    /// `√P_ii` of the batch's covariance.
    pub(super) fn sd(&self, i: usize) -> f64 {
        self.batch.covariance[(i, i)].max(0.0).sqrt()
    }

    /// The position of the batch parameter `name`, where estimated.
    pub(super) fn parameter(&self, name: &str) -> Option<usize> {
        self.batch.parameter_names.iter().position(|n| n == name)
    }

    /// `m·b` as an array (a bias of the corrected pass in the raw magnetometer frame).
    pub(super) fn scaled(&self, b: &Vector3<f64>) -> [f64; 3] {
        a3(&(self.m * b))
    }
}

/// The UTC time of sample `k` of `pass`.
pub(super) fn time_of(pass: &Pass, k: usize) -> String {
    format_utc(&add_seconds(&pass.start, pass.t_s[k]))
}
