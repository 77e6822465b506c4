//! The attitude plots: quaternion, angular velocity, attitude σ.
use super::{per_reading, per_sample, Figure, Inputs, Labels, Series, AXIS};

/// The `quaternion` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn quaternion(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs { result, t_s, .. } = *c;
    let (b, sm) = (&result.series.batch_q, &result.series.smoother_q);
    for i in 0..4 {
        fig.series.push(Series {
            label: format!("q{} batch", i + 1),
            points: per_sample(b, t_s, |v| v[i]),
            dashed: false,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("q{} smoother", i + 1),
            points: per_sample(sm, t_s, |v| v[i]),
            dashed: true,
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
        fig.series.push(Series {
            label: format!("gyro {}", AXIS[i]),
            points: per_reading(telemetry, t_s, |s| s.gyro_dps[i]),
            dashed: true,
            colour: 5,
        });
        fig.series.push(Series {
            label: format!("gyro − Δω {}", AXIS[i]),
            points: per_reading(telemetry, t_s, |s| Some(s.gyro_dps[i]? - gb?[i])),
            dashed: false,
            colour: 4,
        });
        fig.series.push(Series {
            label: format!("Ω{} reconstructed", AXIS[i]),
            points: per_sample(w, t_s, |v| v[i]),
            dashed: false,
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
        dashed: false,
        colour: 0,
    });
    ("Attitude uncertainty (batch)", "deg")
}
