//! The field plots: magnitude vs IGRF, components and unit vectors vs the model, residuals.
use super::{per_reading, per_sample, Figure, Inputs, Labels, Series, Stroke, AXIS};

/// The `field_magnitude` plot.
pub(super) fn field_magnitude(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result,
        telemetry,
        t_s,
        bias,
        ..
    } = *c;
    let igrf = &result.series.igrf_total_nt;
    let raw: Vec<(f64, f64)> = telemetry
        .samples
        .iter()
        .zip(t_s)
        .filter_map(|(s, t)| {
            Some((
                *t,
                (s.mag_nt[0]?.powi(2) + s.mag_nt[1]?.powi(2) + s.mag_nt[2]?.powi(2)).sqrt(),
            ))
        })
        .collect();
    let cal: Vec<(f64, f64)> = telemetry
        .samples
        .iter()
        .zip(t_s)
        .filter_map(|(s, t)| {
            let b: Vec<f64> = (0..3)
                .map(|i| Some(s.mag_nt[i]? - bias[i]))
                .collect::<Option<_>>()?;
            Some((*t, (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt()))
        })
        .collect();
    fig.series.push(Series {
        label: "|B| measured".into(),
        points: raw,
        stroke: Stroke::Solid,
        panel: 0,
        colour: 3,
    });
    fig.series.push(Series {
        label: "|B − ΔB| calibrated".into(),
        points: cal,
        stroke: Stroke::Solid,
        panel: 0,
        colour: 0,
    });
    fig.series.push(Series {
        label: "|B| IGRF-14".into(),
        points: per_sample(igrf, t_s, |v| *v),
        stroke: Stroke::Dashed,
        panel: 0,
        colour: 5,
    });
    ("Field magnitude: measured vs IGRF-14", "nT")
}

/// The `field_components` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn field_components(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result,
        telemetry,
        t_s,
        ..
    } = *c;
    let model = &result.series.batch_mag_model_nt;
    for i in 0..3 {
        fig.series.push(Series {
            label: format!("B{} measured", AXIS[i]),
            points: per_reading(telemetry, t_s, |s| s.mag_nt[i]),
            stroke: Stroke::Solid,
            panel: 0,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("B{} model", AXIS[i]),
            points: per_sample(model, t_s, |v| v[i]),
            stroke: Stroke::Dashed,
            panel: 0,
            colour: i,
        });
    }
    ("Field in body axes: measured vs A·B_O + ΔB (batch)", "nT")
}

/// The `unit_vectors` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn unit_vectors(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result,
        telemetry,
        t_s,
        bias,
        ..
    } = *c;
    let model = &result.series.batch_mag_model_nt;
    let unit = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        [v[0] / n, v[1] / n, v[2] / n]
    };
    for i in 0..3 {
        let meas: Vec<(f64, f64)> = telemetry
            .samples
            .iter()
            .zip(t_s)
            .filter_map(|(s, t)| {
                Some((
                    *t,
                    unit([
                        s.mag_nt[0]? - bias[0],
                        s.mag_nt[1]? - bias[1],
                        s.mag_nt[2]? - bias[2],
                    ])[i],
                ))
            })
            .collect();
        let modl = per_sample(model, t_s, |m| {
            unit([m[0] - bias[0], m[1] - bias[1], m[2] - bias[2]])[i]
        });
        fig.series.push(Series {
            label: format!("b{} measured", AXIS[i]),
            points: meas,
            stroke: Stroke::Solid,
            panel: 0,
            colour: i,
        });
        fig.series.push(Series {
            label: format!("b{} model", AXIS[i]),
            points: modl,
            stroke: Stroke::Dashed,
            panel: 0,
            colour: i,
        });
    }
    (
        "Unit vector of the field in body axes: measured vs model (the seed's Φ)",
        "",
    )
}

/// The `residuals` plot.
#[allow(clippy::needless_range_loop)]
pub(super) fn residuals(c: &Inputs<'_>, fig: &mut Figure) -> Labels {
    let Inputs {
        result,
        telemetry,
        t_s,
        ..
    } = *c;
    let model = &result.series.batch_mag_model_nt;
    for i in 0..3 {
        fig.series.push(Series {
            label: format!("ΔB{}", AXIS[i]),
            points: telemetry
                .samples
                .iter()
                .zip(model)
                .zip(t_s)
                .filter_map(|((s, m), t)| Some((*t, s.mag_nt[i]? - m[i])))
                .collect(),
            stroke: Stroke::Solid,
            panel: 0,
            colour: i,
        });
    }
    ("Residuals: measured − model", "nT")
}
