//! The plots an ADCS engineer reads, rendered server-side as SVG with plotters (SVG backend
//! only: no fonts, no browser-side library). Every plot is a function of a run's result
//! document and its pass's telemetry, over an optional time window.
use estimator::pipeline::Report;
use estimator::telemetry::Telemetry;
use plotters::prelude::*;

mod attitude;
mod bias;
pub mod cache;
mod field;

/// The axis names, in component order.
const AXIS: [&str; 3] = ["x", "y", "z"];

/// What every plot is drawn from.
#[derive(Clone, Copy)]
struct Inputs<'a> {
    result: &'a Report,
    telemetry: &'a Telemetry,
    /// Seconds from the pass start of each sample.
    t_s: &'a [f64],
    /// The batch magnetometer bias.
    bias: [f64; 3],
}

/// The lines and ±3σ bands of a plot.
#[derive(Default)]
struct Figure {
    series: Vec<Series>,
    band: Vec<(usize, Band)>,
}

/// A plot's title and y-axis label.
type Labels = (&'static str, &'static str);

/// The plots of `GET /api/v1/runs/{id}/plots/{name}.svg`, in the dashboard's order. The one
/// list: the route, the renderer and the dashboard (through `/api/v1/meta`) all take it from here.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, utoipa::ToSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum PlotName {
    FieldMagnitude,
    FieldComponents,
    UnitVectors,
    Residuals,
    Quaternion,
    AngularVelocity,
    EkfBias,
    AttitudeSigma,
}

impl PlotName {
    /// Every plot, in the dashboard's order.
    pub const ALL: [PlotName; 8] = [
        PlotName::FieldMagnitude,
        PlotName::FieldComponents,
        PlotName::UnitVectors,
        PlotName::Residuals,
        PlotName::Quaternion,
        PlotName::AngularVelocity,
        PlotName::EkfBias,
        PlotName::AttitudeSigma,
    ];

    /// The name in URLs (`field_magnitude`).
    pub fn as_str(self) -> &'static str {
        match self {
            PlotName::FieldMagnitude => "field_magnitude",
            PlotName::FieldComponents => "field_components",
            PlotName::UnitVectors => "unit_vectors",
            PlotName::Residuals => "residuals",
            PlotName::Quaternion => "quaternion",
            PlotName::AngularVelocity => "angular_velocity",
            PlotName::EkfBias => "ekf_bias",
            PlotName::AttitudeSigma => "attitude_sigma",
        }
    }

    /// The plot of a URL name, if there is one.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.as_str() == name)
    }

    /// Every name, comma-separated (for error messages).
    pub fn list() -> String {
        Self::ALL.map(Self::as_str).join(", ")
    }
}

/// Colours readable on the dark dashboard and on paper.
const PALETTE: [RGBColor; 6] = [
    RGBColor(0x4f, 0xc3, 0xf7),
    RGBColor(0xff, 0xb7, 0x4d),
    RGBColor(0x81, 0xc7, 0x84),
    RGBColor(0xe5, 0x73, 0x73),
    RGBColor(0xba, 0x68, 0xc8),
    RGBColor(0xcf, 0xd8, 0xdc),
];

struct Series {
    label: String,
    points: Vec<(f64, f64)>,
    dashed: bool,
    colour: usize,
}

/// `f` of each element of a result series, against its sample's time.
fn per_sample<T>(values: &[T], t_s: &[f64], f: impl Fn(&T) -> f64) -> Vec<(f64, f64)> {
    values.iter().zip(t_s).map(|(v, t)| (*t, f(v))).collect()
}

/// `f` of each telemetry sample, against its time (where it gives a value).
fn per_reading(
    telemetry: &Telemetry,
    t_s: &[f64],
    f: impl Fn(&estimator::telemetry::Sample) -> Option<f64>,
) -> Vec<(f64, f64)> {
    telemetry
        .samples
        .iter()
        .zip(t_s)
        .filter_map(|(s, t)| Some((*t, f(s)?)))
        .collect()
}

/// A ±3σ band: (t, value, 3σ) per sample.
type Band = Vec<(f64, f64, f64)>;

/// Renders `name` as an SVG document (width × height px), limited to `[from_s, to_s]` seconds
/// from the pass start. `None` when the telemetry is empty or drawing fails.
// One index runs over the axis name, the vector component and the colour together.
#[allow(clippy::needless_range_loop)]
pub fn render(
    name: PlotName,
    result: &Report,
    telemetry: &Telemetry,
    window: (Option<f64>, Option<f64>),
    size: (u32, u32),
) -> Option<String> {
    let t0 = telemetry.samples.first()?.time;
    let t_s: Vec<f64> = telemetry
        .samples
        .iter()
        .map(|s| estimator::time::seconds_between(&t0, &s.time))
        .collect();
    let keep = |t: f64| window.0.is_none_or(|a| t >= a) && window.1.is_none_or(|b| t <= b);
    let mut fig = Figure::default();
    let inputs = Inputs {
        result,
        telemetry,
        t_s: &t_s,
        // A calibration-only run has no batch: its calibration's bias.
        bias: result
            .batch
            .as_ref()
            .map_or(result.calibration.mag_bias_nt, |b| b.mag_bias_nt),
    };
    let (title, y_label) = match name {
        PlotName::FieldMagnitude => field::field_magnitude(&inputs, &mut fig),
        PlotName::FieldComponents => field::field_components(&inputs, &mut fig),
        PlotName::UnitVectors => field::unit_vectors(&inputs, &mut fig),
        PlotName::Residuals => field::residuals(&inputs, &mut fig),
        PlotName::Quaternion => attitude::quaternion(&inputs, &mut fig),
        PlotName::AngularVelocity => attitude::angular_velocity(&inputs, &mut fig),
        PlotName::EkfBias => bias::ekf_bias(&inputs, &mut fig),
        PlotName::AttitudeSigma => attitude::attitude_sigma(&inputs, &mut fig),
    };
    let Figure {
        mut series,
        mut band,
    } = fig;
    for s in &mut series {
        s.points.retain(|p| keep(p.0) && p.1.is_finite());
    }
    for (_, b) in &mut band {
        b.retain(|p| keep(p.0) && p.1.is_finite() && p.2.is_finite());
    }
    let all = series.iter().flat_map(|s| s.points.iter().copied()).chain(
        band.iter()
            .flat_map(|(_, b)| b.iter().flat_map(|p| [(p.0, p.1 - p.2), (p.0, p.1 + p.2)])),
    );
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    let (y0, y1) = (y0 - pad, y1 + pad);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&RGBColor(0x12, 0x16, 0x1c)).ok()?;
        let fg = RGBColor(0xe0, 0xe6, 0xea);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16).into_font().color(&fg))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)
            .ok()?;
        chart
            .configure_mesh()
            .x_desc("s from pass start")
            .y_desc(y_label)
            .axis_style(fg)
            .light_line_style(RGBColor(0x26, 0x2d, 0x36))
            .bold_line_style(RGBColor(0x33, 0x3b, 0x46))
            .label_style(("sans-serif", 12).into_font().color(&fg))
            .draw()
            .ok()?;
        for (i, b) in &band {
            let c = PALETTE[*i % PALETTE.len()];
            let upper: Vec<(f64, f64)> = b.iter().map(|p| (p.0, p.1 + p.2)).collect();
            let lower: Vec<(f64, f64)> = b.iter().rev().map(|p| (p.0, p.1 - p.2)).collect();
            let poly: Vec<(f64, f64)> = upper.into_iter().chain(lower).collect();
            chart
                .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.2).filled())))
                .ok()?;
        }
        for s in &series {
            // Thin long series so a one-hour pass stays a light document (≤ 1200 points a line).
            let stride = (s.points.len() / 1200).max(1);
            let pts: Vec<(f64, f64)> = s.points.iter().step_by(stride).copied().collect();
            let c = PALETTE[s.colour % PALETTE.len()];
            let style = ShapeStyle {
                color: c.to_rgba(),
                filled: false,
                stroke_width: 1,
            };
            let drawn = if s.dashed {
                chart.draw_series(DashedLineSeries::new(pts, 4, 3, style))
            } else {
                chart.draw_series(LineSeries::new(pts, style))
            };
            drawn
                .ok()?
                .label(s.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
        }
        chart
            .configure_series_labels()
            .background_style(RGBColor(0x1b, 0x21, 0x29).mix(0.9))
            .border_style(RGBColor(0x33, 0x3b, 0x46))
            .label_font(("sans-serif", 11).into_font().color(&fg))
            .draw()
            .ok()?;
        root.present().ok()?;
    }
    // A viewBox lets the page scale the plot to its column.
    Some(svg.replacen(
        "<svg ",
        &format!("<svg viewBox=\"0 0 {} {}\" ", size.0, size.1),
        1,
    ))
}
