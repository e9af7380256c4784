//! The loop's report: position error per controller, trajectory and condition with 95 % intervals,
//! the MPC on each model against the MPC on the nominal one, and the summary figure (the
//! robustness study's, a panel per trajectory and condition).

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::figures::FigureError;
use crate::robust::report::{Cell, Report, Stat, build};
use crate::robust::{ControllerId, FlightRecord};

use super::{LearnedStudy, LoopController, LoopRecord, MpcModel};

/// The report of a study directory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LoopReport {
    /// The columns: `TRAJECTORY / CONDITION`, trajectory-major.
    pub columns: Vec<String>,
    /// The controllers, in table order.
    pub controllers: Vec<String>,
    /// Every cell (the robustness study's, its condition the column).
    pub cells: Vec<Cell>,
    /// Flights the study lists but the directory does not hold.
    pub missing: usize,
    /// Per MPC file and column: each model's position error over the nominal model's.
    pub ratios: Vec<ModelRatios>,
}

/// One MPC file in one column: its models against the nominal model.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelRatios {
    /// The MPC file.
    pub file: String,
    /// The column.
    pub column: String,
    /// `(model, its mean position MAE / the nominal model's)`, in the study's model order
    /// (NaN where a flight of either crashed).
    pub vs_nominal: Vec<(MpcModel, f64)>,
    /// The lowest mean position MAE of a controller that is no MPC (flights without a crash),
    /// and its name.
    pub best_other: Option<(String, f64)>,
}

fn column(trajectory: &str, condition: &str) -> String {
    format!("{trajectory} / {condition}")
}

/// Aggregates the records of a study.
pub fn build_report(study: &LearnedStudy, records: &[LoopRecord]) -> LoopReport {
    let controllers = study.controllers();
    let ids: Vec<ControllerId> = controllers.iter().map(|c| ControllerId::Baseline(c.name())).collect();
    let as_robust = |r: &LoopRecord| FlightRecord {
        id: r.id.clone(),
        condition: column(&r.trajectory, &r.condition),
        controller: ControllerId::Baseline(r.controller.name()),
        seed: r.seed,
        outcome: r.outcome,
        crash: r.crash,
        metrics: r.metrics,
        estimation: None,
    };
    let flights: Vec<FlightRecord> = records.iter().map(as_robust).collect();
    let (mut columns, mut cells, mut missing) = (Vec::new(), Vec::new(), 0);
    for p in study.test_paths() {
        for c in study.conditions() {
            let col = column(&p.name, &c.name);
            let part: Report = build(std::slice::from_ref(&col), &ids, c.seeds, &[], &flights);
            cells.extend(part.cells);
            missing += part.missing;
            columns.push(col);
        }
    }
    let mean = |col: &str, name: &str| {
        cells
            .iter()
            .find(|c| c.condition == col && c.controller == name && c.crashed == 0)
            .map_or(f64::NAN, |c| c.position_mae_m.mean)
    };
    let mut ratios = Vec::new();
    for file in &study.config().test.mpc {
        let nominal = LoopController::Mpc { file: file.clone(), model: MpcModel::Nominal }.name();
        for col in &columns {
            let base = mean(col, &nominal);
            let vs_nominal = study
                .config()
                .test
                .models
                .iter()
                .map(|&m| (m, mean(col, &LoopController::Mpc { file: file.clone(), model: m }.name()) / base))
                .collect();
            let best_other = controllers
                .iter()
                .filter(|c| matches!(c, LoopController::File(_)))
                .map(|c| (c.name(), mean(col, &c.name())))
                .filter(|(_, v)| v.is_finite())
                .min_by(|a, b| a.1.total_cmp(&b.1));
            ratios.push(ModelRatios { file: file.clone(), column: col.clone(), vs_nominal, best_other });
        }
    }
    LoopReport {
        columns,
        controllers: controllers.iter().map(LoopController::name).collect(),
        cells,
        missing,
        ratios,
    }
}

fn cm(s: &Stat) -> String {
    match (s.n, s.ci95.is_finite()) {
        (0, _) => "-".into(),
        (_, false) => format!("{:.2}", s.mean * 100.0),
        (_, true) => format!("{:.2} ± {:.2}", s.mean * 100.0, s.ci95 * 100.0),
    }
}

impl LoopReport {
    /// The cell of a column and controller.
    pub fn cell(&self, column: &str, controller: &str) -> Option<&Cell> {
        self.cells.iter().find(|c| c.condition == column && c.controller == controller)
    }

    /// The tables in Markdown.
    pub fn markdown(&self) -> String {
        let mut s = String::from(
            "Position MAE (cm: the mean of the x, y, z MAEs) on the true vehicle, held-out trajectories; mean over the flights that tracked to the end ± the half-width of its 95 % interval over the seeds (one flight in a condition without noise); `k/n crashed` where some did not.\n\n",
        );
        s.push_str("| controller |");
        for c in &self.columns {
            s.push_str(&format!(" {c} |"));
        }
        s.push_str("\n|---|");
        s.push_str(&"---:|".repeat(self.columns.len()));
        s.push('\n');
        for ctl in &self.controllers {
            s.push_str(&format!("| {ctl} |"));
            for col in &self.columns {
                let text = match self.cell(col, ctl) {
                    None => "-".into(),
                    Some(c) if c.crashed > 0 && c.position_mae_m.n == 0 => {
                        format!("{}/{} crashed", c.crashed, c.flights)
                    }
                    Some(c) if c.crashed > 0 => {
                        format!("{} ({}/{} crashed)", cm(&c.position_mae_m), c.crashed, c.flights)
                    }
                    Some(c) => cm(&c.position_mae_m),
                };
                s.push_str(&format!(" {text} |"));
            }
            s.push('\n');
        }
        if !self.ratios.is_empty() {
            let models: Vec<MpcModel> = self.ratios[0].vs_nominal.iter().map(|(m, _)| *m).collect();
            s.push_str("\nEach model's MPC against the same file on the nominal model (position MAE ratio; below 1 is better; the goal: learned <= 0.5), and the best controller that is no MPC:\n\n| MPC file | column |");
            for m in &models {
                s.push_str(&format!(" {} |", m.name()));
            }
            s.push_str(" best other (cm) |\n|---|---|");
            s.push_str(&"---:|".repeat(models.len() + 1));
            s.push('\n');
            for r in &self.ratios {
                s.push_str(&format!("| {} | {} |", r.file, r.column));
                for (_, v) in &r.vs_nominal {
                    s.push_str(&if v.is_finite() { format!(" {v:.3} |") } else { " - |".into() });
                }
                match &r.best_other {
                    Some((n, v)) => s.push_str(&format!(" {n}: {:.2} |\n", v * 100.0)),
                    None => s.push_str(" - |\n"),
                }
            }
        }
        if self.missing > 0 {
            s.push_str(&format!("\n{} flights of the study are not in the directory yet.\n", self.missing));
        }
        s
    }

    /// The cells as CSV (one row per column and controller, metres).
    pub fn csv(&self) -> String {
        let mut s = String::from("trajectory_condition,controller,flights,crashed,position_mae_m,ci95_m\n");
        for c in &self.cells {
            s.push_str(&format!(
                "{},{},{},{},{},{}\n",
                c.condition, c.controller, c.flights, c.crashed, c.position_mae_m.mean, c.position_mae_m.ci95
            ));
        }
        s
    }

    /// The figure of error per model: a panel per trajectory (columns) and condition (rows); in
    /// each the position MAE of every MPC file against the model it predicts with (mean and 95 %
    /// interval; the files tuned for the realistic conditions dashed, as in the robustness
    /// study's figures), and every other controller as a level line across the panel in its
    /// colour; a cross at the top where every flight of a cell crashed, a hollow marker where
    /// some did.
    pub fn models_figure(
        &self,
        trajectories: &[String],
        conditions: &[String],
        models: &[MpcModel],
    ) -> Result<String, FigureError> {
        let e = |m: &dyn std::fmt::Debug| FigureError {
            figure: "the loop's models figure",
            message: format!("{m:?}"),
        };
        let is_mpc = |c: &str| models.iter().any(|m| c.ends_with(&format!(" [{}]", m.name())));
        let files: Vec<String> = {
            let mut f: Vec<String> = Vec::new();
            for c in self.controllers.iter().filter(|c| is_mpc(c)) {
                let file = c[..c.rfind(" [").expect("an MPC row")].to_string();
                if !f.contains(&file) {
                    f.push(file);
                }
            }
            f
        };
        let others: Vec<&String> = self.controllers.iter().filter(|c| !is_mpc(c)).collect();
        let (lo, hi) = self
            .cells
            .iter()
            .filter(|c| c.position_mae_m.n > 0 && c.position_mae_m.mean > 0.0)
            .flat_map(|c| {
                let s = c.position_mae_m;
                let h = if s.ci95.is_finite() { s.ci95 } else { 0.0 };
                [(s.mean - h).max(s.mean * 0.5), s.mean + h]
            })
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let (lo, hi) = if lo.is_finite() { (lo * 100.0 / 1.5, hi * 100.0 * 1.5) } else { (1e-3, 1.0) };
        let top = hi * 1.8;
        let n = models.len().max(1);
        let mut svg = String::new();
        {
            let (cols, rows) = (trajectories.len().max(1), conditions.len().max(1));
            let root = SVGBackend::with_string(&mut svg, (460 * cols as u32 + 40, 75 + 380 * rows as u32))
                .into_drawing_area();
            root.fill(&WHITE).map_err(|x| e(&x))?;
            let root = root
                .titled(
                    "position MAE (cm) on the true vehicle by the MPC's model (95 % intervals; level lines: the other controllers)",
                    ("sans-serif", 15),
                )
                .map_err(|x| e(&x))?;
            // The panels, and a strip below them for the key (a key inside a panel hides points).
            let (area, strip) = root.split_vertically(380 * rows as u32);
            let panels = area.split_evenly((rows, cols));
            for (i, panel) in panels.iter().enumerate() {
                let (cond, traj) = (&conditions[i / cols], &trajectories[i % cols]);
                let col = column(traj, cond);
                let mut chart = ChartBuilder::on(panel)
                    .caption(&col, ("sans-serif", 14))
                    .margin(8)
                    .margin_right(14)
                    .x_label_area_size(30)
                    .y_label_area_size(50)
                    .build_cartesian_2d(-0.5..(n as f64 - 0.5), (lo..top).log_scale())
                    .map_err(|x| e(&x))?;
                let names: Vec<&str> = models.iter().map(|m| m.name()).collect();
                chart
                    .configure_mesh()
                    .disable_x_mesh()
                    .x_labels(n)
                    .x_label_formatter(&|x| {
                        let k = x.round();
                        if (x - k).abs() < 1e-6 && k >= 0.0 {
                            names.get(k as usize).map_or(String::new(), |s| s.to_string())
                        } else {
                            String::new()
                        }
                    })
                    .x_label_style(("sans-serif", 11))
                    .y_label_formatter(&|y| if *y > hi * 1.01 { String::new() } else { format!("{y}") })
                    .y_desc("cm")
                    .draw()
                    .map_err(|x| e(&x))?;
                for (k, name) in others.iter().enumerate() {
                    let Some(c) = self.cell(&col, name) else { continue };
                    let s = c.position_mae_m;
                    let color = crate::figures::family_color(name, k);
                    if s.n == 0 || s.mean.is_nan() || s.mean <= 0.0 {
                        // Every flight crashed: no line (the key says so).
                        continue;
                    }
                    let y = s.mean * 100.0;
                    let line = vec![(-0.5, y), (n as f64 - 0.5, y)];
                    let style = color.stroke_width(1);
                    if name.contains("realistic") {
                        chart.draw_series(DashedLineSeries::new(line, 5, 4, style)).map_err(|x| e(&x))?;
                    } else {
                        chart.draw_series(LineSeries::new(line, style)).map_err(|x| e(&x))?;
                    }
                }
                for file in &files {
                    let color = crate::figures::family_color(file, 0);
                    // The files' line styles: solid, the files tuned for the realistic
                    // conditions dashed (the study's convention), the whole offset estimate dotted.
                    let (dash, gap) = if file.contains("offset-free") {
                        (2, 3)
                    } else if file.contains("realistic") {
                        (6, 4)
                    } else {
                        (0, 0)
                    };
                    // The line's runs of models that tracked, broken where one did not.
                    let mut runs: Vec<Vec<(f64, f64)>> = vec![Vec::new()];
                    for (m, model) in models.iter().enumerate() {
                        let name = format!("{file} [{}]", model.name());
                        let tracked = self.cell(&col, &name).is_some_and(|c| {
                            let s = c.position_mae_m;
                            s.n > 0 && s.mean > 0.0
                        });
                        if !tracked && runs.last().is_some_and(|r| !r.is_empty()) {
                            runs.push(Vec::new());
                        }
                        let Some(c) = self.cell(&col, &name) else { continue };
                        let s = c.position_mae_m;
                        let x = m as f64;
                        if s.n == 0 || s.mean.is_nan() || s.mean <= 0.0 {
                            if c.crashed > 0 {
                                chart
                                    .draw_series(std::iter::once(Cross::new(
                                        (x, hi * 1.3),
                                        6,
                                        color.stroke_width(2),
                                    )))
                                    .map_err(|x| e(&x))?;
                            }
                            continue;
                        }
                        let (mean, h) =
                            (s.mean * 100.0, if s.ci95.is_finite() { s.ci95 * 100.0 } else { 0.0 });
                        if h > 0.0 {
                            let whisker = vec![(x, (mean - h).max(mean * 0.5)), (x, mean + h)];
                            chart
                                .draw_series(std::iter::once(PathElement::new(
                                    whisker,
                                    color.stroke_width(2),
                                )))
                                .map_err(|x| e(&x))?;
                        }
                        let style = if c.crashed > 0 { color.stroke_width(2) } else { color.filled() };
                        chart
                            .draw_series(std::iter::once(Circle::new((x, mean), 4, style)))
                            .map_err(|x| e(&x))?;
                        runs.last_mut().expect("a run").push((x, mean));
                    }
                    let style = color.stroke_width(2);
                    for run in runs.into_iter().filter(|r| !r.is_empty()) {
                        if dash > 0 {
                            chart
                                .draw_series(DashedLineSeries::new(run, dash, gap, style))
                                .map_err(|x| e(&x))?;
                        } else {
                            chart.draw_series(LineSeries::new(run, style)).map_err(|x| e(&x))?;
                        }
                    }
                }
            }
            // The key: each series' line pattern and name in a row; a controller whose every
            // flight crashed in every panel is named with a cross.
            let crashed_everywhere = |name: &str| {
                self.columns
                    .iter()
                    .all(|col| self.cell(col, name).is_none_or(|c| c.position_mae_m.n == 0 && c.crashed > 0))
            };
            let mut keys: Vec<(String, RGBColor, (i32, i32), bool)> = others
                .iter()
                .enumerate()
                .map(|(k, name)| {
                    let dash = if name.contains("realistic") { (5, 4) } else { (0, 0) };
                    (name.to_string(), crate::figures::family_color(name, k), dash, crashed_everywhere(name))
                })
                .collect();
            for file in &files {
                let dash = if file.contains("offset-free") {
                    (2, 3)
                } else if file.contains("realistic") {
                    (6, 4)
                } else {
                    (0, 0)
                };
                keys.push((format!("{file} (MPC)"), crate::figures::family_color(file, 0), dash, false));
            }
            let mut x = 60;
            for (name, color, (d, g), crashed) in keys {
                let style = color.stroke_width(2);
                if crashed {
                    strip.draw(&Cross::new((x + 10, 20), 5, style)).map_err(|x| e(&x))?;
                } else {
                    let mut a = 0;
                    while a < 24 {
                        let b = if d > 0 { (a + d).min(24) } else { 24 };
                        strip
                            .draw(&PathElement::new(vec![(x + a, 20), (x + b, 20)], style))
                            .map_err(|x| e(&x))?;
                        a = if d > 0 { a + d + g } else { 24 };
                    }
                }
                let label = if crashed { format!("{name}: every flight crashed") } else { name };
                strip.draw(&Text::new(label.clone(), (x + 30, 14), ("sans-serif", 12))).map_err(|x| e(&x))?;
                x += 44 + 7 * label.len() as i32;
            }
            root.present().map_err(|x| e(&x))?;
        }
        Ok(svg)
    }

    /// The summary figure: a panel per trajectory and condition, every controller's mean and 95 %
    /// interval on a log axis (the robustness study's figure).
    pub fn figure(&self) -> Result<String, FigureError> {
        // The row labels' room is the robustness study's: the longest model name shortened.
        let short = |name: &str| name.replace("[identified-vehicle]", "[vehicle file]");
        let report = Report {
            reference: self.columns.first().cloned().unwrap_or_default(),
            conditions: self.columns.clone(),
            controllers: self.controllers.iter().map(|c| short(c)).collect(),
            cells: self
                .cells
                .iter()
                .map(|c| Cell { controller: short(&c.controller), ..c.clone() })
                .collect(),
            missing: self.missing,
            pinns: Vec::new(),
        };
        report.summary_figure()
    }
}
