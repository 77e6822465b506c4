//! The attitude plots: quaternion, angular velocity, attitude σ.
use super::{arr, comp, Figure, Inputs, Labels, Series, AXIS};
use serde_json::Value;

/// The `quaternion` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn quaternion(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs { result, t_s, .. } = *c;
    let (b, sm) = (arr(result, "batch_q"), arr(result, "smoother_q"));
    for i in 0..4 {
        fig.series.push(Series {
            label: format!("q{} batch", i + 1),
            points: b
                .iter()
                .zip(t_s)
                .filter_map(|(v, t)| Some((*t, comp(v, i)?)))
                .collect(),
            dashed: false,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("q{} smoother", i + 1),
            points: sm
                .iter()
                .zip(t_s)
                .filter_map(|(v, t)| Some((*t, comp(v, i)?)))
                .collect(),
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
    let w = arr(result, "batch_omega_abs_dps");
    let gb = result.get("gyro_bias_dps").cloned().unwrap_or(Value::Null);
    for i in 0..3 {
        fig.series.push(Series {
            label: format!("gyro {}", AXIS[i]),
            points: telemetry
                .samples
                .iter()
                .zip(t_s)
                .filter_map(|(s, t)| Some((*t, s.gyro_dps[i]?)))
                .collect(),
            dashed: true,
            colour: 5,
        });
        fig.series.push(Series {
            label: format!("gyro − Δω {}", AXIS[i]),
            points: telemetry
                .samples
                .iter()
                .zip(t_s)
                .filter_map(|(s, t)| Some((*t, s.gyro_dps[i]? - comp(&gb, i)?)))
                .collect(),
            dashed: false,
            colour: 4,
        });
        fig.series.push(Series {
            label: format!("Ω{} reconstructed", AXIS[i]),
            points: w
                .iter()
                .zip(t_s)
                .filter_map(|(v, t)| Some((*t, comp(v, i)?)))
                .collect(),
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
    let s = arr(result, "batch_attitude_sigma_deg");
    fig.series.push(Series {
        label: "batch attitude 1σ".into(),
        points: s
            .iter()
            .zip(t_s)
            .filter_map(|(v, t)| Some((*t, v.as_f64()?)))
            .collect(),
        dashed: false,
        colour: 0,
    });
    ("Attitude uncertainty (batch)", "deg")
}
