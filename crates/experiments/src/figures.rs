//! The figures of the paper as SVG text: the path in the xy plane against the reference at
//! 5.8 s, 12.4 s and 25.2 s (Figure 4), the twelve state time series (Figure 5) and the error time
//! series of every model (Figures 6-9). The caller writes the strings to files.

use control_pid::FlatModel;
use plotters::prelude::*;
use quad_dynamics::Trajectory;
use quad_dynamics::rotation::wrap_angle;
use quad_dynamics::state::idx;

use crate::flight::{AXES, desired_at};
use crate::trajectory::Path;

/// A flown trajectory with its name.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend name.
    pub name: &'a str,
    /// The flight.
    pub record: &'a Trajectory,
}

/// A figure that could not be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("drawing {figure}: {message}")]
pub struct FigureError {
    /// Which figure.
    pub figure: &'static str,
    /// The drawing library's message.
    pub message: String,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn err<E: std::fmt::Debug>(figure: &'static str) -> impl Fn(E) -> FigureError {
    move |e| FigureError { figure, message: format!("{e:?}") }
}

fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad)..(hi + pad)
}

/// Figure 4: the xy path of every flight against the reference, up to 5.8 s, 12.4 s and 25.2 s.
pub fn path_figure(path: &Path, series: &[Series<'_>]) -> Result<String, FigureError> {
    let e = err("the path figure");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1500, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let panels = root.split_evenly((1, 3));
        let reference: Vec<(f64, f64)> =
            (0..=2520).map(|k| path.at(k as f64 * 0.01)).map(|r| (r.position.x, r.position.y)).collect();
        for (panel, t_end) in panels.iter().zip([5.8, 12.4, 25.2]) {
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("xy path up to t = {t_end} s"), ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(-2.4f64..2.4, -2.4f64..2.4)
                .map_err(&e)?;
            chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(&e)?;
            let upto = (t_end * 100.0) as usize;
            chart
                .draw_series(LineSeries::new(reference[..=upto].iter().copied(), BLACK.stroke_width(1)))
                .map_err(&e)?
                .label("reference")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
            for (i, s) in series.iter().enumerate() {
                let c = PALETTE[i % PALETTE.len()];
                let pts = s
                    .record
                    .samples
                    .iter()
                    .take_while(|p| p.t <= t_end + 1e-9)
                    .map(|p| (p.state[idx::POS], p.state[idx::POS + 1]));
                chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                    .map_err(&e)?
                    .label(s.name)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(&e)?;
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// Figure 5: the twelve states (position, Euler angles, velocity, body rates) of each flight
/// against time, with the reference position and flatness attitude.
pub fn states_figure(path: &Path, model: &FlatModel, series: &[Series<'_>]) -> Result<String, FigureError> {
    let e = err("the states figure");
    let names = [
        "x (m)",
        "y (m)",
        "z (m)",
        "roll (rad)",
        "pitch (rad)",
        "yaw (rad)",
        "vx (m/s)",
        "vy (m/s)",
        "vz (m/s)",
        "p (rad/s)",
        "q (rad/s)",
        "r (rad/s)",
    ];
    let index = [
        idx::POS,
        idx::POS + 1,
        idx::POS + 2,
        idx::EULER,
        idx::EULER + 1,
        idx::EULER + 2,
        idx::VEL,
        idx::VEL + 1,
        idx::VEL + 2,
        idx::OMEGA,
        idx::OMEGA + 1,
        idx::OMEGA + 2,
    ];
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1600, 1100)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let t_end = path.duration();
        for (k, panel) in root.split_evenly((4, 3)).iter().enumerate() {
            let col = index[k];
            let reference: Vec<(f64, f64)> = if k < 6 {
                (0..=(t_end * 20.0) as usize)
                    .map(|j| j as f64 * 0.05)
                    .map(|t| (t, desired_at(model, path, t)[k]))
                    .collect()
            } else {
                Vec::new()
            };
            let y = range(
                series
                    .iter()
                    .flat_map(|s| s.record.samples.iter().map(move |p| p.state[col]))
                    .chain(reference.iter().map(|p| p.1)),
            );
            let mut chart = ChartBuilder::on(panel)
                .caption(names[k], ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(55)
                .build_cartesian_2d(0f64..t_end, y)
                .map_err(&e)?;
            chart.configure_mesh().x_desc("t (s)").draw().map_err(&e)?;
            if !reference.is_empty() {
                chart.draw_series(LineSeries::new(reference, BLACK.stroke_width(1))).map_err(&e)?;
            }
            for (i, s) in series.iter().enumerate() {
                let c = PALETTE[i % PALETTE.len()];
                let pts = s.record.samples.iter().map(|p| (p.t, p.state[col]));
                let drawn = chart.draw_series(LineSeries::new(pts, c.stroke_width(1))).map_err(&e)?;
                if k == 0 {
                    drawn.label(s.name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
            }
            if k == 0 {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(&e)?;
            }
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// Figures 6-9: the error (desired minus flown) of every flight on each of the six axes.
pub fn errors_figure(path: &Path, model: &FlatModel, series: &[Series<'_>]) -> Result<String, FigureError> {
    let e = err("the errors figure");
    let index = [idx::POS, idx::POS + 1, idx::POS + 2, idx::EULER, idx::EULER + 1, idx::EULER + 2];
    let errors: Vec<Vec<[f64; 6]>> = series
        .iter()
        .map(|s| {
            s.record
                .samples
                .iter()
                .map(|p| {
                    let d = desired_at(model, path, p.t);
                    std::array::from_fn(|a| {
                        let v = d[a] - p.state[index[a]];
                        if a >= 3 { wrap_angle(v) } else { v }
                    })
                })
                .collect()
        })
        .collect();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1600, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        for (a, panel) in root.split_evenly((2, 3)).iter().enumerate() {
            let y = range(errors.iter().flat_map(|es| es.iter().map(move |v| v[a])));
            let unit = if a < 3 { "m" } else { "rad" };
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("error in {} ({unit})", AXES[a]), ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(28)
                .y_label_area_size(60)
                .build_cartesian_2d(0f64..path.duration(), y)
                .map_err(&e)?;
            chart.configure_mesh().x_desc("t (s)").draw().map_err(&e)?;
            for (i, (s, es)) in series.iter().zip(&errors).enumerate() {
                let c = PALETTE[i % PALETTE.len()];
                let pts = s.record.samples.iter().zip(es).map(|(p, v)| (p.t, v[a]));
                let drawn = chart.draw_series(LineSeries::new(pts, c.stroke_width(1))).map_err(&e)?;
                if a == 0 {
                    drawn.label(s.name).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                }
            }
            if a == 0 {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .draw()
                    .map_err(&e)?;
            }
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}
