//! The attitude plots: quaternion, angular velocity, attitude σ.
use super::{per_reading, per_sample, Figure, Inputs, Labels, Series, Stroke, AXIS};

/// The `quaternion` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn quaternion(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs { result, t_s, .. } = *c;
    let (b, sm) = (&result.series.batch_q, &result.series.smoother_q);
    for i in 0..4 {
        fig.series.push(Series {
            label: format!("q{} batch", i + 1),
            points: per_sample(b, t_s, |v| v[i]),
            stroke: Stroke::Solid,
            panel: 0,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("q{} smoother", i + 1),
            points: per_sample(sm, t_s, |v| v[i]),
            stroke: Stroke::Dashed,
            panel: 0,
            colour: i,
        });
    }
    ("Attitude quaternion (orbital → body, scalar last)", "")
}

/// The `angular_velocity` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn angular_velocity(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result,
        telemetry,
        t_s,
        ..
    } = *c;
    let w = &result.series.batch_omega_abs_dps;
    let gb = result.gyro_bias_dps;
    for i in 0..3 {
        // One colour per axis; the raw gyro dashed, the gyro less its bias dotted, the
        // reconstruction solid (they were all one white dash: issue 24).
        fig.series.push(Series {
            label: format!("gyro {}", AXIS[i]),
            points: per_reading(telemetry, t_s, |s| s.gyro_dps[i]),
            stroke: Stroke::Dashed,
            panel: 0,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("gyro − Δω {}", AXIS[i]),
            points: per_reading(telemetry, t_s, |s| Some(s.gyro_dps[i]? - gb?[i])),
            stroke: Stroke::Dotted,
            panel: 0,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("Ω{} reconstructed", AXIS[i]),
            points: per_sample(w, t_s, |v| v[i]),
            stroke: Stroke::Solid,
            panel: 0,
            colour: i,
        });
    }
    (
        "Angular velocity: reconstructed vs gyro, before and after bias removal",
        "deg/s",
    )
}

/// The `attitude_sigma` plot.
pub(super) fn attitude_sigma(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs { result, t_s, .. } = *c;
    let s = &result.series.batch_attitude_sigma_deg;
    fig.series.push(Series {
        label: "batch attitude 1σ".into(),
        points: per_sample(s, t_s, |v| *v),
        stroke: Stroke::Solid,
        panel: 0,
        colour: 0,
    });
    ("Attitude uncertainty (batch)", "deg")
}
