//! The bias plot: the EKF magnetometer bias with ±3σ, one panel (and y scale) per axis.
use super::{Figure, Inputs, Labels, Series, Stroke, AXIS};

/// The `ekf_bias` plot: three stacked panels, each on its own scale over the 1st–99th
/// percentile of its band, so that the band stays visible after the filter's first minutes
/// (one shared ±6000 nT scale flattened it: issue 24).
#[allow(clippy::needless_range_loop)]
pub(super) fn ekf_bias(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result, t_s, bias, ..
    } = *c;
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
            stroke: Stroke::Solid,
            panel: i,
            colour: i,
        });
        // The batch estimate the filter should settle on, where there is one.
        if result.batch.is_some() && !pts.is_empty() {
            fig.series.push(Series {
                label: format!("ΔB{} batch", AXIS[i]),
                points: vec![(pts[0].0, bias[i]), (pts[pts.len() - 1].0, bias[i])],
                stroke: Stroke::Dashed,
                panel: i,
                colour: 5,
            });
        }
        fig.band.push((i, i, pts));
        fig.panels.push(format!("ΔB{} [nT]", AXIS[i]));
    }
    fig.robust_y = true;
    ("Magnetometer bias: EKF estimate with ±3σ, per axis", "nT")
}
