//! The figures of the paper as SVG text: the path in the xy plane against the reference at
//! 5.8 s, 12.4 s and 25.2 s (Figure 4), the twelve state time series (Figure 5) and the error time
//! series of every model (Figures 6-9). The caller writes the strings to files.

use control_pid::FlatModel;
use plotters::prelude::*;
use quad_dynamics::Trajectory;
use quad_dynamics::rotation::wrap_angle;
use quad_dynamics::state::idx;

use flight::trajectory::Path;
use flight::{AXES, desired_at};

mod summary;
pub use summary::{IntervalMark, IntervalPanel, SummaryEntry, interval_figure, summary_figure};

/// A flown trajectory with its name.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Legend name (its family, the text before ` (`, picks the colour: [`family_color`]).
    pub name: &'a str,
    /// The flight.
    pub record: &'a Trajectory,
    /// When the flight crashed, s: it is drawn up to then, marked there with a cross, and does
    /// not set the axes.
    pub crash_s: Option<f64>,
}

impl<'a> Series<'a> {
    /// A flight that did not crash.
    pub fn new(name: &'a str, record: &'a Trajectory) -> Self {
        Series { name, record, crash_s: None }
    }

    /// The samples drawn: up to the crash.
    fn drawn(&self) -> impl Iterator<Item = &'a quad_dynamics::Sample> + Clone {
        let end = self.crash_s.unwrap_or(f64::INFINITY);
        self.record.samples.iter().take_while(move |p| p.t <= end + 1e-9)
    }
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

const PALETTE: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(0, 0, 128),
];

/// The `i`-th colour of the figures' palette (cycling).
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// The controller families and their colours, the same in every figure of the project (the
/// family is the text of a row's name before ` (`: `PID (pid-tuned)` is a PID).
pub const FAMILIES: [(&str, RGBColor); 7] = [
    ("PID", RGBColor(31, 119, 180)),
    ("FOPID", RGBColor(255, 127, 14)),
    ("PID+FF", RGBColor(44, 160, 44)),
    ("SE(3)", RGBColor(214, 39, 40)),
    ("LQR", RGBColor(148, 103, 189)),
    ("PINN", RGBColor(140, 86, 75)),
    ("MPC", RGBColor(227, 119, 194)),
];

/// The family of a row's name (`PID (pid-tuned)` -> `PID`) or of a bundled controller file's
/// (`pidff-realistic`, `cf-se3-tuned`, `pinn-in-pid-tuned`), if it is one of [`FAMILIES`].
pub fn family(name: &str) -> Option<&'static str> {
    let head = name.split(" (").next().unwrap_or(name);
    let head = head.split(' ').next().unwrap_or(head);
    if let Some((f, _)) = FAMILIES.iter().find(|(f, _)| *f == head) {
        return Some(f);
    }
    let stem = name.strip_prefix("cf-").unwrap_or(name);
    [
        ("pidff", "PID+FF"),
        ("fopid", "FOPID"),
        ("pid", "PID"),
        ("se3", "SE(3)"),
        ("lqr", "LQR"),
        ("mpc", "MPC"),
        ("pinn", "PINN"),
    ]
    .iter()
    .find(|(prefix, _)| stem.starts_with(prefix))
    .map(|(_, f)| *f)
}

/// The PINN controllers' colours, by the optimizer in their name (`PINN (Adam)`).
pub const PINN_OPTIMIZERS: [(&str, RGBColor); 5] = [
    ("Adam", RGBColor(140, 86, 75)),
    ("SGD", RGBColor(188, 189, 34)),
    ("RLFGD", RGBColor(23, 190, 207)),
    ("CFGD", RGBColor(0, 0, 128)),
    ("GLFGD", RGBColor(255, 152, 150)),
];

/// Colours of the series that are no controller (models, sweeps): none of the controllers' nor
/// black (the reference's and the measurements').
const OTHERS: [RGBColor; 8] = [
    RGBColor(127, 127, 127),
    RGBColor(230, 171, 2),
    RGBColor(0, 128, 128),
    RGBColor(102, 166, 30),
    RGBColor(166, 118, 29),
    RGBColor(117, 112, 179),
    RGBColor(231, 41, 138),
    RGBColor(27, 158, 119),
];

/// The colour of a series, the same for a controller in every figure of the project: its
/// family's ([`FAMILIES`]; a PINN by its optimizer, [`PINN_OPTIMIZERS`]), else the `fallback`-th
/// of the colours of no controller.
pub fn family_color(name: &str, fallback: usize) -> RGBColor {
    match family(name) {
        Some(f) => {
            let family = FAMILIES.iter().find(|(g, _)| *g == f).expect("a family").1;
            let optimizer = PINN_OPTIMIZERS.iter().find(|(o, _)| name.contains(&format!("({o}")));
            match optimizer {
                Some((_, c)) if f == "PINN" => *c,
                _ => family,
            }
        }
        None => OTHERS[fallback % OTHERS.len()],
    }
}

/// The `k`-th darker shade of `c` (k = 0: `c`): a second or third member of one family in a
/// panel keeps its family's hue and is told apart from the first.
pub fn shade(c: RGBColor, k: usize) -> RGBColor {
    let f = 0.62f64.powi(k as i32);
    let d = |v: u8| (f64::from(v) * f).round() as u8;
    RGBColor(d(c.0), d(c.1), d(c.2))
}

/// Whether a controller file is one of those tuned or built for the realistic conditions: named
/// `*-realistic`, or the offset-free MPC (mpc-realistic with every estimate of its offsets).
pub fn tuned_for_realistic(name: &str) -> bool {
    name.contains("realistic") || name.contains("offset-free")
}

/// At most one series per family (the first given of each: callers pass them best first), the
/// series of no family after them, at most `max` in all.
pub fn best_of_each_family<'a>(series: &[Series<'a>], max: usize) -> Vec<Series<'a>> {
    let mut seen: Vec<Option<&str>> = Vec::new();
    let mut out = Vec::new();
    for s in series {
        let f = family(s.name);
        if f.is_some() && seen.contains(&f) {
            continue;
        }
        seen.push(f);
        out.push(*s);
        if out.len() == max {
            break;
        }
    }
    out
}

/// Size of the crash marks, pixels.
const CROSS_PX: i32 = 6;

fn err<E: std::fmt::Debug>(figure: &'static str) -> impl Fn(E) -> FigureError {
    move |e| FigureError { figure, message: format!("{e:?}") }
}

/// The span of the finite `values`, padded by 5 %; `None` without a finite value.
fn span(values: impl Iterator<Item = f64>) -> Option<std::ops::Range<f64>> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if lo > hi {
        return None;
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    Some((lo - pad)..(hi + pad))
}

/// [`span`], or `0..1` without a finite value (a figure of nothing still draws, and an axis is
/// never infinite or NaN, on which the drawing library would not end).
fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    span(values).unwrap_or(0.0..1.0)
}

/// Figure 4: the xy path of every flight against the reference, up to the paper's 5.8 s, 12.4 s
/// and the end (for another duration than the star's 25.2 s, at the same fractions of it), and the
/// whole path in 3D (axes x, z up, y). The axes follow the reference and the flights that did not
/// crash (equal scales in x and y); a crashed flight is drawn up to its crash and marked there
/// with a cross, its time in the legend.
pub fn path_figure(path: &Path, series: &[Series<'_>]) -> Result<String, FigureError> {
    let e = err("the path figure");
    let duration = path.duration();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (2000, 520)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let panels = root.split_evenly((1, 4));
        // The reference every 10 ms, once for the four panels.
        let n_ref = (duration * 100.0).round() as usize;
        let reference3: Vec<(f64, f64, f64)> = (0..=n_ref)
            .map(|k| path.at((k as f64 * 0.01).min(duration)).position)
            .map(|p| (p.x, p.z, p.y))
            .collect();
        let reference: Vec<(f64, f64)> = reference3.iter().map(|&(x, _, y)| (x, y)).collect();
        let kept = || series.iter().filter(|s| s.crash_s.is_none());
        let xs = range(
            reference.iter().map(|p| p.0).chain(kept().flat_map(|s| s.drawn().map(|p| p.state[idx::POS]))),
        );
        let ys = range(
            reference
                .iter()
                .map(|p| p.1)
                .chain(kept().flat_map(|s| s.drawn().map(|p| p.state[idx::POS + 1]))),
        );
        // Equal scales: the larger span, centred on each axis.
        let half = 0.5 * (xs.end - xs.start).max(ys.end - ys.start) * 1.05;
        let (cx, cy) = (0.5 * (xs.start + xs.end), 0.5 * (ys.start + ys.end));
        let (xr, yr) = ((cx - half)..(cx + half), (cy - half)..(cy + half));
        let ends = [5.8 / 25.2 * duration, 12.4 / 25.2 * duration, duration];
        for (k, (panel, t_end)) in panels.iter().zip(ends).enumerate() {
            let mut chart = ChartBuilder::on(panel)
                .caption(format!("xy path up to t = {t_end:.1} s"), ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(xr.clone(), yr.clone())
                .map_err(&e)?;
            chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(&e)?;
            let upto = ((t_end * 100.0).round() as usize).min(reference.len() - 1);
            chart
                .draw_series(LineSeries::new(reference[..=upto].iter().copied(), BLACK.stroke_width(1)))
                .map_err(&e)?
                .label("reference")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
            for (i, s) in series.iter().enumerate() {
                let c = family_color(s.name, i);
                let pts: Vec<(f64, f64)> = s
                    .drawn()
                    .take_while(|p| p.t <= t_end + 1e-9)
                    .map(|p| (p.state[idx::POS], p.state[idx::POS + 1]))
                    .collect();
                let label = legend_label(s.name, s.crash_s);
                chart
                    .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
                    .map_err(&e)?
                    .label(label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                if let Some(&last) = pts.last()
                    && s.crash_s.is_some_and(|t| t <= t_end + 1e-9)
                {
                    chart.draw_series(std::iter::once(crash_mark(last, c))).map_err(&e)?;
                }
            }
            // The legend once, where the first panel's path is not yet.
            if k == 0 {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::LowerRight)
                    .background_style(WHITE)
                    .border_style(BLACK)
                    .draw()
                    .map_err(&e)?;
            }
        }
        // The whole flight in 3D: the paper's Figure 4 shows the path in space as well.
        // z at the scale of x and y: the path in space as it is, not its height noise magnified.
        let zs = range(
            reference3
                .iter()
                .map(|p| p.1)
                .chain(kept().flat_map(|s| s.drawn().map(|p| p.state[idx::POS + 2]))),
        );
        let cz = 0.5 * (zs.start + zs.end);
        let hz = half.max(0.5 * (zs.end - zs.start));
        let zr = (cz - hz)..(cz + hz);
        let mut chart = ChartBuilder::on(&panels[3])
            .caption("path in space, whole flight", ("sans-serif", 18))
            .margin(10)
            .build_cartesian_3d(xr.clone(), zr.clone(), yr.clone())
            .map_err(&e)?;
        chart.configure_axes().draw().map_err(&e)?;
        chart.draw_series(LineSeries::new(reference3, BLACK.stroke_width(1))).map_err(&e)?;
        let inside = |p: &(f64, f64, f64)| xr.contains(&p.0) && zr.contains(&p.1) && yr.contains(&p.2);
        for (i, s) in series.iter().enumerate() {
            let c = family_color(s.name, i);
            // A crashed flight in 3D up to where it leaves the box (3D charts do not clip).
            let pts: Vec<(f64, f64, f64)> = s
                .drawn()
                .map(|p| (p.state[idx::POS], p.state[idx::POS + 2], p.state[idx::POS + 1]))
                .take_while(inside)
                .collect();
            chart.draw_series(LineSeries::new(pts, c.stroke_width(2))).map_err(&e)?;
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// A series' legend entry: its name, and its crash time if it crashed.
fn legend_label(name: &str, crash_s: Option<f64>) -> String {
    match crash_s {
        Some(t) => format!("{name} (crashed at {t:.2} s)"),
        None => name.to_string(),
    }
}

/// A crash's mark: a cross at `at` (the legend gives the time).
fn crash_mark(at: (f64, f64), c: RGBColor) -> Cross<(f64, f64), i32> {
    Cross::new(at, CROSS_PX, c.stroke_width(3))
}

/// One panel of a time-series figure: a title, an optional reference line (black) and one line
/// per flight (or, for predictions, several disjoint pieces per series), in the order of the
/// legend; the y axis spans everything drawn unless `y` fixes it.
struct Panel {
    title: String,
    reference: Vec<(f64, f64)>,
    lines: Vec<Vec<Vec<(f64, f64)>>>,
    y: Option<std::ops::Range<f64>>,
}

/// Draws panels in a `rows x cols` grid over `x` (the x axis labelled `x_desc`), with the
/// legend in the first one; series `i` in its family's colour ([`family_color`]). `crashes[i]`
/// (absent: none) is the crash time of series `i`: its lines end there (the caller cuts them),
/// a cross marks their last point, and they do not set the y axes.
#[allow(clippy::too_many_arguments)]
fn time_panels(
    figure: &'static str,
    size: (u32, u32),
    grid: (usize, usize),
    x: std::ops::Range<f64>,
    x_desc: &str,
    y_label_px: u32,
    names: &[&str],
    crashes: &[Option<f64>],
    panels: Vec<Panel>,
) -> Result<String, FigureError> {
    let crashed = |i: usize| crashes.get(i).copied().flatten();
    let e = err(figure);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        for (k, (area, panel)) in root.split_evenly(grid).iter().zip(panels).enumerate() {
            // The flights that did not crash and the reference set the axis; when every flight
            // crashed and there is no reference, all of them do.
            let y = panel.y.clone().unwrap_or_else(|| {
                let kept = panel.lines.iter().enumerate().filter(|(i, _)| crashed(*i).is_none());
                span(kept.flat_map(|(_, l)| l.iter().flatten()).chain(&panel.reference).map(|p| p.1))
                    .unwrap_or_else(|| range(panel.lines.iter().flatten().flatten().map(|p| p.1)))
            });
            let mut chart = ChartBuilder::on(area)
                .caption(panel.title, ("sans-serif", 16))
                .margin(8)
                .margin_right(24)
                .x_label_area_size(28)
                .y_label_area_size(y_label_px)
                .build_cartesian_2d(x.clone(), y)
                .map_err(&e)?;
            chart.configure_mesh().x_desc(x_desc).draw().map_err(&e)?;
            if !panel.reference.is_empty() {
                chart.draw_series(LineSeries::new(panel.reference, BLACK.stroke_width(1))).map_err(&e)?;
            }
            for (i, (pieces, name)) in panel.lines.into_iter().zip(names).enumerate() {
                let c = family_color(name, i);
                let last = pieces.last().and_then(|p| p.last()).copied();
                for (j, piece) in pieces.into_iter().enumerate() {
                    let drawn = chart.draw_series(LineSeries::new(piece, c.stroke_width(1))).map_err(&e)?;
                    if k == 0 && j == 0 {
                        let label = legend_label(name, crashed(i));
                        drawn
                            .label(label)
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
                    }
                }
                if let (true, Some(at)) = (crashed(i).is_some(), last) {
                    chart.draw_series(std::iter::once(crash_mark(at, c))).map_err(&e)?;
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

/// Figure 5: the twelve states (position, Euler angles, velocity, body rates) of each flight
/// against time, with the reference position and flatness attitude.
pub fn states_figure(path: &Path, model: &FlatModel, series: &[Series<'_>]) -> Result<String, FigureError> {
    const NAMES: [&str; 12] = [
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
    let (p, e, v, w) = (idx::POS, idx::EULER, idx::VEL, idx::OMEGA);
    let index = [p, p + 1, p + 2, e, e + 1, e + 2, v, v + 1, v + 2, w, w + 1, w + 2];
    let t_end = path.duration();
    // The reference (position and flatness attitude) at 20 Hz, computed once for the six panels.
    let reference: Vec<(f64, [f64; 6])> = (0..=(t_end * 20.0) as usize)
        .map(|j| j as f64 * 0.05)
        .map(|t| (t, desired_at(model, path, t)))
        .collect();
    let panels = (0..12)
        .map(|k| Panel {
            title: NAMES[k].into(),
            reference: if k < 6 { reference.iter().map(|(t, d)| (*t, d[k])).collect() } else { Vec::new() },
            lines: series
                .iter()
                .map(|s| vec![s.drawn().map(|x| (x.t, x.state[index[k]])).collect()])
                .collect(),
            y: None,
        })
        .collect();
    let names: Vec<&str> = series.iter().map(|s| s.name).collect();
    let crashes: Vec<Option<f64>> = series.iter().map(|s| s.crash_s).collect();
    time_panels("the states figure", (1600, 1100), (4, 3), 0.0..t_end, "t (s)", 55, &names, &crashes, panels)
}

/// The smallest error drawn by [`errors_figure`], m or rad.
pub const ERROR_FLOOR: f64 = 1e-7;

/// Figures 6-9: the error (desired minus flown) of every flight on each of the six axes, as
/// log10 |e| (floored at [`ERROR_FLOOR`]).
pub fn errors_figure(path: &Path, model: &FlatModel, series: &[Series<'_>]) -> Result<String, FigureError> {
    let index = [idx::POS, idx::POS + 1, idx::POS + 2, idx::EULER, idx::EULER + 1, idx::EULER + 2];
    // The flights share their tick times: the desired values are computed once per time.
    let mut desired: Vec<(f64, [f64; 6])> = Vec::new();
    let errors: Vec<Vec<(f64, [f64; 6])>> = series
        .iter()
        .map(|s| {
            s.drawn()
                .enumerate()
                .map(|(j, x)| {
                    if desired.get(j).is_none_or(|d| d.0 != x.t) {
                        desired.truncate(j);
                        desired.push((x.t, desired_at(model, path, x.t)));
                    }
                    let d = desired[j].1;
                    let err = std::array::from_fn(|a| {
                        let v = d[a] - x.state[index[a]];
                        if a >= 3 { wrap_angle(v) } else { v }
                    });
                    (x.t, err)
                })
                .collect()
        })
        .collect();
    // On a log scale of |e|: the controllers compared differ by orders of magnitude, and on
    // linear axes the good ones vanish beside a bad one. Errors below the floor sit on it.
    let panels = (0..6)
        .map(|a| Panel {
            title: format!("log10 |error in {}| ({})", AXES[a], if a < 3 { "m" } else { "rad" }),
            reference: Vec::new(),
            lines: errors
                .iter()
                .map(|es| vec![es.iter().map(|(t, v)| (*t, v[a].abs().max(ERROR_FLOOR).log10())).collect()])
                .collect(),
            y: None,
        })
        .collect();
    let names: Vec<&str> = series.iter().map(|s| s.name).collect();
    let crashes: Vec<Option<f64>> = series.iter().map(|s| s.crash_s).collect();
    time_panels(
        "the errors figure",
        (1600, 800),
        (2, 3),
        0.0..path.duration(),
        "t (s)",
        60,
        &names,
        &crashes,
        panels,
    )
}

/// Prediction error against horizon (the identification protocol's figure): one panel per
/// quantity (`titles`), one line per model, `curves[m][h - 1][q]` the mean error of model `m` at
/// horizon `h` steps of `dt_s`; the x axis in milliseconds.
pub fn horizon_figure(
    titles: &[&str; 4],
    names: &[&str],
    curves: &[Vec<[f64; 4]>],
    dt_s: f64,
) -> Result<String, FigureError> {
    let steps = curves.iter().map(Vec::len).max().unwrap_or(0);
    let panels = titles
        .iter()
        .enumerate()
        .map(|(q, title)| Panel {
            title: title.to_string(),
            reference: Vec::new(),
            lines: curves
                .iter()
                .map(|c| {
                    vec![c.iter().enumerate().map(|(h, m)| ((h + 1) as f64 * dt_s * 1e3, m[q])).collect()]
                })
                .collect(),
            y: None,
        })
        .collect();
    time_panels(
        "the horizon figure",
        (1000, 720),
        (2, 2),
        0.0..steps as f64 * dt_s * 1e3,
        "horizon (ms)",
        60,
        names,
        &[],
        panels,
    )
}

/// A series of disjoint pieces (a model's open-loop predictions from several start points).
#[derive(Debug, Clone)]
pub struct Segments {
    /// Legend name.
    pub name: String,
    /// The pieces: `(t, six values)` in time order.
    pub segments: Vec<Vec<(f64, [f64; 6])>>,
}

/// Six panels (`titles`) of a measured signal (black) against the pieces of every series (a
/// model's predictions from several start points), over the measured signal's time span. The y
/// axes follow the measured signal (widened by half its span on each side): a prediction that
/// runs off leaves the panel instead of flattening the others. `caption` heads the first panel.
pub fn segments_figure(
    caption: &str,
    titles: &[&str; 6],
    measured: &[(f64, [f64; 6])],
    series: &[Segments],
) -> Result<String, FigureError> {
    let (Some(t0), Some(t1)) = (measured.first().map(|m| m.0), measured.last().map(|m| m.0)) else {
        return Err(FigureError { figure: "the predictions figure", message: "no measured samples".into() });
    };
    let panels = (0..6)
        .map(|q| {
            let r = range(measured.iter().map(|m| m.1[q]));
            let half = (r.end - r.start) * 0.5;
            Panel {
                title: if q == 0 { format!("{caption}: {}", titles[q]) } else { titles[q].to_string() },
                reference: measured.iter().map(|m| (m.0, m.1[q])).collect(),
                lines: series
                    .iter()
                    .map(|s| {
                        s.segments.iter().map(|seg| seg.iter().map(|p| (p.0, p.1[q])).collect()).collect()
                    })
                    .collect(),
                y: Some(r.start - half..r.end + half),
            }
        })
        .collect();
    let names: Vec<&str> = series.iter().map(|s| s.name.as_str()).collect();
    time_panels("the predictions figure", (1500, 800), (2, 3), t0..t1, "t (s)", 60, &names, &[], panels)
}
