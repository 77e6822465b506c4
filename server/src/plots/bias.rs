//! The bias plot: the EKF magnetometer bias with ±3σ.
use super::{Figure, Inputs, Labels, Series, AXIS};

/// The `ekf_bias` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn ekf_bias(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs { result, t_s, .. } = *c;
    let (b, s) = (
        &result.series.ekf_mag_bias_nt,
        &result.series.ekf_mag_bias_sigma_nt,
    );
    for i in 0..3 {
        let pts: Vec<(f64, f64, f64)> = b
            .iter()
            .zip(s)
            .zip(t_s)
            .map(|((v, sg), t)| (*t, v[i], 3.0 * sg[i]))
            .collect();
        fig.series.push(Series {
            label: format!("ΔB{} EKF", AXIS[i]),
            points: pts.iter().map(|p| (p.0, p.1)).collect(),
            dashed: false,
            colour: i,
        });
        fig.band.push((i, pts));
    }
    ("Magnetometer bias: EKF estimate with ±3σ", "nT")
}
