//! The plots an ADCS engineer reads, rendered server-side as SVG with plotters (SVG backend
//! only: no fonts, no browser-side library). Every plot is a function of a run's result
//! document and its pass's telemetry, over an optional time window.
use estimator::pipeline::Report;
use estimator::telemetry::Telemetry;
use plotters::prelude::*;

mod attitude;
mod bias;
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
    /// (panel, colour, band).
    band: Vec<(usize, usize, Band)>,
    /// The y labels of a plot drawn as stacked panels, one y scale each (empty: one panel).
    panels: Vec<String>,
    /// Each panel's y range from the 1st–99th percentile of its values rather than all.
    robust_y: bool,
}

/// A plot's title and y-axis label.
type Labels = (&'static str, &'static str);

/// The plots of `GET /api/v1/runs/{id}/plots/{name}.svg`, in the dashboard's order. The one
/// list: the route, the renderer and the dashboard (through `/api/v1/meta`) all take it from here.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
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

/// How a line is stroked: solid for estimates, dashed for a model or raw sensor, dotted for a
/// corrected sensor, so that traces of one axis (one colour) stay apart in print too.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Stroke {
    Solid,
    Dashed,
    Dotted,
}

struct Series {
    label: String,
    points: Vec<(f64, f64)>,
    stroke: Stroke,
    colour: usize,
    /// The panel (one y scale each) it is drawn in; 0 for single-panel plots.
    panel: usize,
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

/// The `q`-quantile (0..1) of `v` (sorted in place), by the nearest rank.
fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// The y range of one panel: every point and band edge, or with `robust` the 1st to 99th
/// percentile of them, so that a filter's first minutes (σ of thousands of nT) do not flatten
/// the rest of the pass; what lies outside is drawn at the edge.
fn y_range<'a>(
    series: impl Iterator<Item = &'a Series>,
    bands: &[&Band],
    robust: bool,
) -> (f64, f64) {
    let mut ys: Vec<f64> = series
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .chain(
            bands
                .iter()
                .flat_map(|b| b.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2])),
        )
        .filter(|y| y.is_finite())
        .collect();
    if ys.is_empty() {
        return (0.0, 1.0);
    }
    let (y0, y1) = if robust {
        (quantile(&mut ys, 0.01), quantile(&mut ys, 0.99))
    } else {
        ys.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
                (a.min(*y), b.max(*y))
            })
    };
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    (y0 - pad, y1 + pad)
}

/// Renders `name` as an SVG document (width × height px), limited to `[from_s, to_s]` seconds
/// from the pass start. `None` when the telemetry is empty or drawing fails. The document is
/// well-formed XML (one `viewBox`, from plotters), so that it opens on its own and in reports.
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
        panels,
        robust_y,
    } = fig;
    for s in &mut series {
        s.points.retain(|p| keep(p.0) && p.1.is_finite());
    }
    for (_, _, b) in &mut band {
        b.retain(|p| keep(p.0) && p.1.is_finite() && p.2.is_finite());
    }
    let (x0, x1) = x_range(&series, &band);
    // One panel per y scale: the labels of a multi-panel figure, or the plot's one label.
    let labels: Vec<String> = if panels.is_empty() {
        vec![y_label.to_string()]
    } else {
        panels
    };
    let fg = RGBColor(0xe0, 0xe6, 0xea);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&RGBColor(0x12, 0x16, 0x1c)).ok()?;
        let root = root
            .titled(title, ("sans-serif", 18).into_font().color(&fg))
            .ok()?;
        let areas = root.split_evenly((labels.len(), 1));
        for (panel, (area, label)) in areas.iter().zip(&labels).enumerate() {
            let in_panel = |s: &&Series| s.panel == panel;
            let bands: Vec<&Band> = band
                .iter()
                .filter(|(p, _, _)| *p == panel)
                .map(|(_, _, b)| b)
                .collect();
            let (y0, y1) = y_range(series.iter().filter(in_panel), &bands, robust_y);
            let clip = |y: f64| y.clamp(y0, y1);
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .ok()?;
            chart
                .configure_mesh()
                // The time axis is named once, under the last panel.
                .x_desc(if panel + 1 == labels.len() {
                    "s from pass start"
                } else {
                    ""
                })
                .y_desc(label.as_str())
                .axis_style(fg)
                .light_line_style(RGBColor(0x26, 0x2d, 0x36))
                .bold_line_style(RGBColor(0x33, 0x3b, 0x46))
                .label_style(("sans-serif", 14).into_font().color(&fg))
                .draw()
                .ok()?;
            for (_, i, b) in band.iter().filter(|(p, _, _)| *p == panel) {
                let c = PALETTE[*i % PALETTE.len()];
                let upper = b.iter().map(|p| (p.0, clip(p.1 + p.2)));
                let lower = b.iter().rev().map(|p| (p.0, clip(p.1 - p.2)));
                let poly: Vec<(f64, f64)> = upper.chain(lower).collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.25).filled())))
                    .ok()?;
            }
            for s in series.iter().filter(in_panel) {
                draw_line(&mut chart, s, (y0, y1))?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .background_style(RGBColor(0x1b, 0x21, 0x29).mix(0.85))
                .border_style(RGBColor(0x33, 0x3b, 0x46))
                .label_font(("sans-serif", 13).into_font().color(&fg))
                .draw()
                .ok()?;
        }
        root.present().ok()?;
    }
    Some(svg)
}

/// The time span the series and bands cover [s], `0..1` when they are empty, never empty.
fn x_range(series: &[Series], band: &[(usize, usize, Band)]) -> (f64, f64) {
    let xs = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.0))
        .chain(band.iter().flat_map(|(_, _, b)| b.iter().map(|p| p.0)));
    let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
        (a.min(x), b.max(x))
    });
    if !x0.is_finite() {
        (x0, x1) = (0.0, 1.0);
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    (x0, x1)
}

/// Draws series `s` on `chart`, clipped to the panel's `y` range, stroked as its `stroke`
/// says, with a legend swatch stroked the same.
fn draw_line<'a, 'b: 'a>(
    chart: &mut ChartContext<
        'a,
        SVGBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    s: &Series,
    y: (f64, f64),
) -> Option<()> {
    // Thin long series so a one-hour pass stays a light document (≤ 1200 points a
    // line).
    let stride = (s.points.len() / 1200).max(1);
    let pts: Vec<(f64, f64)> = s
        .points
        .iter()
        .step_by(stride)
        .map(|p| (p.0, p.1.clamp(y.0, y.1)))
        .collect();
    let c = PALETTE[s.colour % PALETTE.len()];
    let style = ShapeStyle {
        color: c.to_rgba(),
        filled: false,
        stroke_width: if s.stroke == Stroke::Solid { 2 } else { 1 },
    };
    let drawn = match s.stroke {
        Stroke::Solid => chart.draw_series(LineSeries::new(pts, style)),
        Stroke::Dashed => chart.draw_series(DashedLineSeries::new(pts, 6, 4, style)),
        Stroke::Dotted => chart.draw_series(DashedLineSeries::new(pts, 2, 3, style)),
    };
    // The legend's swatch is stroked as the line is.
    let marks: [(i32, i32); 3] = match s.stroke {
        Stroke::Solid => [(0, 8), (8, 16), (16, 20)],
        Stroke::Dashed => [(0, 7), (11, 18), (18, 20)],
        Stroke::Dotted => [(0, 2), (6, 8), (12, 14)],
    };
    drawn.ok()?.label(s.label.clone()).legend(move |(x, y_px)| {
        let seg = |(a, b): (i32, i32)| PathElement::new(vec![(a, 0), (b, 0)], style);
        EmptyElement::at((x, y_px)) + seg(marks[0]) + seg(marks[1]) + seg(marks[2])
    });
    Some(())
}
