//! The summary figures: every flight of a result on log axes ([`summary_figure`], the main job's)
//! and means over seeds with their 95 % intervals in small panels ([`interval_figure`], the
//! study's and the grid's).

use plotters::prelude::*;

use super::{CROSS_PX, FigureError, err, family_color};

/// One flight of a [`summary_figure`].
#[derive(Debug, Clone, Copy)]
pub struct SummaryEntry<'a> {
    /// The controller (a row of the figure; its family picks the colour).
    pub name: &'a str,
    /// The condition (the marker's shape).
    pub condition: &'a str,
    /// Mean of the position axes' MAE, m.
    pub position_mae_m: f64,
    /// Mean of the attitude axes' MAE, rad.
    pub attitude_mae_rad: f64,
    /// When it crashed, s (a cross at the panel's right edge instead of a value).
    pub crash_s: Option<f64>,
}

/// The summary of a result: per controller (one row each, in the order given) and condition
/// (one marker shape each: a filled circle, a triangle, a bar), the position and the attitude MAE
/// on log axes. A crashed flight is not a value: its condition's shape crossed out, in a column
/// of its own at the right (one slot per condition) with its crash time; a flight without a
/// finite error is left out. The key to the shapes is the line under the panels.
pub fn summary_figure(entries: &[SummaryEntry<'_>]) -> Result<String, FigureError> {
    let e = err("the summary figure");
    let mut names: Vec<&str> = Vec::new();
    let mut conditions: Vec<&str> = Vec::new();
    for en in entries {
        if !names.contains(&en.name) {
            names.push(en.name);
        }
        if !conditions.contains(&en.condition) {
            conditions.push(en.condition);
        }
    }
    if names.is_empty() {
        return Err(FigureError { figure: "the summary figure", message: "no flight to summarise".into() });
    }
    let rows = names.len() as i32;
    let any_crash = entries.iter().any(|en| en.crash_s.is_some());
    let height = 110 + 28 * names.len() as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1400, height)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let (plots, key) = root.split_vertically(height - 30);
        let panels = plots.split_evenly((1, 2));
        type Quantity = fn(&SummaryEntry<'_>) -> f64;
        let quantities: [(&str, Quantity); 2] = [
            ("position MAE (m), mean of x, y, z", |en| en.position_mae_m),
            ("attitude MAE (rad), mean of roll, pitch, yaw", |en| en.attitude_mae_rad),
        ];
        let shape = |c_i: usize, at: (f64, SegmentValue<i32>), row: i32, color: RGBColor, filled: bool| {
            let style = if filled { color.filled() } else { color.stroke_width(2) };
            let mark: DynElement<'static, SVGBackend, (f64, SegmentValue<i32>)> = match c_i % 3 {
                0 => Circle::new(at, 6, style).into_dyn(),
                1 => TriangleMarker::new(at, 7, style).into_dyn(),
                _ => Rectangle::new(
                    [(at.0 / 1.04, SegmentValue::Exact(row)), (at.0 * 1.04, SegmentValue::Exact(row + 1))],
                    style,
                )
                .into_dyn(),
            };
            mark
        };
        for (q, (panel, (title, value))) in panels.iter().zip(quantities).enumerate() {
            let flown = entries.iter().filter(|en| en.crash_s.is_none()).map(value);
            let (lo, hi) = flown
                .filter(|v| v.is_finite() && *v > 0.0)
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
            let (lo, hi) = if lo.is_finite() { (lo / 2.0, hi * 2.0) } else { (1e-6, 1.0) };
            // The crash column: one and a half decades beyond the largest value.
            let top = if any_crash { hi * 10f64.powf(1.5) } else { hi };
            let slot = |c_i: usize| hi * 10f64.powf(0.25 + 0.5 * (c_i % 3) as f64);
            let mut chart = ChartBuilder::on(panel)
                .caption(title, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(if q == 0 { 190 } else { 10 })
                .build_cartesian_2d((lo..top).log_scale(), (0..rows - 1).into_segmented())
                .map_err(&e)?;
            let label = |v: &SegmentValue<i32>| match v {
                // The first row at the top, as in the tables.
                SegmentValue::CenterOf(i) if q == 0 => {
                    names.get((rows - 1 - *i) as usize).map_or(String::new(), |n| n.to_string())
                }
                _ => String::new(),
            };
            chart
                .configure_mesh()
                .y_labels(names.len())
                .y_label_formatter(&label)
                .x_label_formatter(&|x| if *x > hi * 1.01 { String::new() } else { format!("{x:.0e}") })
                .draw()
                .map_err(&e)?;
            if any_crash {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(hi * 1.3, SegmentValue::Exact(0)), (top, SegmentValue::Exact(rows))],
                        RGBColor(245, 245, 245).filled(),
                    )))
                    .map_err(&e)?;
                chart
                    .draw_series(std::iter::once(Text::new(
                        "crashed",
                        (hi * 1.5, SegmentValue::Exact(rows)),
                        ("sans-serif", 13).into_font(),
                    )))
                    .map_err(&e)?;
            }
            for (c_i, cond) in conditions.iter().enumerate() {
                for en in entries.iter().filter(|en| en.condition == *cond) {
                    let index = names.iter().position(|n| *n == en.name).expect("a row");
                    let color = family_color(en.name, index);
                    let row = rows - 1 - index as i32;
                    let v = value(en);
                    if let Some(t) = en.crash_s {
                        let at = (slot(c_i), SegmentValue::CenterOf(row));
                        chart
                            .draw_series(std::iter::once(shape(c_i, at.clone(), row, color, false)))
                            .map_err(&e)?;
                        chart
                            .draw_series([
                                Cross::new(at.clone(), CROSS_PX + 2, color.stroke_width(2)).into_dyn(),
                                Text::new(
                                    format!("{t:.1} s"),
                                    (at.0 * 1.35, at.1),
                                    ("sans-serif", 11).into_font(),
                                )
                                .into_dyn(),
                            ])
                            .map_err(&e)?;
                    } else if v.is_finite() && v > 0.0 {
                        let at = (v, SegmentValue::CenterOf(row));
                        chart
                            .draw_series(std::iter::once(shape(c_i, at, row, color, c_i % 3 == 0)))
                            .map_err(&e)?;
                    }
                }
            }
        }
        let shapes = ["filled circle", "triangle", "bar"];
        let text: Vec<String> =
            conditions.iter().enumerate().map(|(i, c)| format!("{}: {c}", shapes[i % 3])).collect();
        key.draw_text(
            &format!(
                "{}; colour: the controller; a crossed-out shape: the flight crashed (at the time beside it)",
                text.join(", ")
            ),
            &("sans-serif", 14).into_font().color(&BLACK),
            (200, 6),
        )
        .map_err(&e)?;
        root.present().map_err(&e)?;
    }
    Ok(svg)
}

/// One row of a panel of an [`interval_figure`]: a mean over seeds with its 95 % interval, or
/// the mark of a row none of whose runs counted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalMark {
    /// The mean over the runs that count (NaN, or not above zero, when none did).
    pub mean: f64,
    /// Half-width of its 95 % interval (NaN or 0: no whisker).
    pub ci95: f64,
    /// Some runs failed (crashed, diverged): the mean, over the others, is drawn hollow; with
    /// no run counted, a cross.
    pub failed: bool,
    /// Some runs were landed by the failsafe: with no run counted, a triangle.
    pub landed: bool,
}

/// One panel of an [`interval_figure`].
#[derive(Debug, Clone, PartialEq)]
pub struct IntervalPanel {
    /// Its caption.
    pub caption: String,
    /// Panels of the same quantity share their (log) axis.
    pub quantity: usize,
    /// A mark per row name, in the order of the names (`None`: nothing drawn).
    pub marks: Vec<Option<IntervalMark>>,
}

/// Many results at a glance: small panels, `columns` to a row, each the same rows (`names`, the
/// first at the top, coloured by [`family_color`]) and a log axis shared by the panels of one
/// quantity; in each the mean as a dot with its 95 % interval as a whisker (hollow: some runs
/// failed), a row none of whose runs counted a cross at the right edge if some failed and a
/// triangle if the failsafe landed some. `title` says so in the caller's words.
pub fn interval_figure(
    figure: &'static str,
    title: &str,
    names: &[String],
    columns: usize,
    panels: &[IntervalPanel],
) -> Result<String, FigureError> {
    let e = err(figure);
    let columns = columns.max(1);
    let rows = panels.len().div_ceil(columns).max(1);
    let n = names.len().max(1) as i32;
    let panel_h = 60 + 16 * names.len() as u32;
    // The axis of each quantity: the means and their whiskers, a factor 2 of room either side.
    let range = |quantity: usize| {
        let (lo, hi) = panels
            .iter()
            .filter(|p| p.quantity == quantity)
            .flat_map(|p| p.marks.iter().flatten())
            .filter(|m| m.mean.is_finite() && m.mean > 0.0)
            .flat_map(|m| {
                let h = if m.ci95.is_finite() { m.ci95 } else { 0.0 };
                [(m.mean - h).max(m.mean * 0.5), m.mean + h]
            })
            .filter(|v| v.is_finite() && *v > 0.0)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        if lo.is_finite() { (lo / 2.0, hi * 2.0) } else { (1e-6, 1.0) }
    };
    let label_px = 120.max(5 * names.iter().map(|s| s.chars().count()).max().unwrap_or(0) as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1600, 40 + panel_h * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(&e)?;
        let root = root.titled(title, ("sans-serif", 16)).map_err(&e)?;
        let areas = root.split_evenly((rows, columns));
        for (area, panel) in areas.iter().zip(panels) {
            let (lo, hi) = range(panel.quantity);
            let top = hi * 4.0;
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.caption, ("sans-serif", 14))
                .margin(6)
                .margin_right(16)
                .x_label_area_size(22)
                .y_label_area_size(label_px)
                .build_cartesian_2d((lo..top).log_scale(), (0..n - 1).into_segmented())
                .map_err(&e)?;
            let label = |v: &SegmentValue<i32>| match v {
                // The first row at the top, as in the tables.
                SegmentValue::CenterOf(i) => names.get((n - 1 - *i) as usize).cloned().unwrap_or_default(),
                _ => String::new(),
            };
            chart
                .configure_mesh()
                .y_labels(names.len())
                .y_label_formatter(&label)
                .y_label_style(("sans-serif", 10))
                .x_labels(4)
                .x_label_formatter(&|x| if *x > hi * 1.01 { String::new() } else { format!("{x:.0e}") })
                .x_label_style(("sans-serif", 10))
                .draw()
                .map_err(&e)?;
            for (row, (name, mark)) in names.iter().zip(&panel.marks).enumerate() {
                let Some(m) = mark else { continue };
                let color = family_color(name, row);
                let y = SegmentValue::CenterOf(n - 1 - row as i32);
                if !(m.mean.is_finite() && m.mean > 0.0) {
                    // No run counted: failures a cross, failsafe landings a triangle (both when
                    // some of each).
                    if m.failed {
                        let cross = Cross::new((hi * 2.0, y.clone()), 5, color.stroke_width(2));
                        chart.draw_series(std::iter::once(cross)).map_err(&e)?;
                    }
                    if m.landed {
                        let landed = TriangleMarker::new((hi * 1.2, y), 5, color.stroke_width(2));
                        chart.draw_series(std::iter::once(landed)).map_err(&e)?;
                    }
                    continue;
                }
                if m.ci95.is_finite() && m.ci95 > 0.0 {
                    let (a, b) = ((m.mean - m.ci95).max(m.mean * 0.5), m.mean + m.ci95);
                    chart
                        .draw_series(std::iter::once(PathElement::new(
                            vec![(a, y.clone()), (b, y.clone())],
                            color.stroke_width(2),
                        )))
                        .map_err(&e)?;
                }
                let style = if m.failed { color.stroke_width(2) } else { color.filled() };
                chart.draw_series(std::iter::once(Circle::new((m.mean, y), 4, style))).map_err(&e)?;
            }
        }
        root.present().map_err(&e)?;
    }
    Ok(svg)
}
