//! The robustness study's report: per condition and controller, the mean and 95 % confidence
//! interval over seeds of the position and attitude MAE, the largest error, the crashes, the
//! rotor energy, and the ratio to the same controller's flight in the reference condition (the
//! study's first); the sweeps as figures.
//!
//! Statistics are over the flights that tracked to the end; crashed flights and flights the
//! failsafe landed are counted, never averaged. The interval is Student's: `mean +- t(0.975, n-1) s / sqrt(n)`.

use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use super::{ControllerId, FlightOutcome, FlightRecord, PinnRecord, Study};
use crate::figures::{FigureError, IntervalMark, IntervalPanel, interval_figure, tuned_for_realistic};

/// The mean of a sample and the half-width of its 95 % confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Stat {
    /// Sample size.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// Half-width of the 95 % interval (NaN below two samples).
    pub ci95: f64,
}

impl Stat {
    /// The statistics of `values` (summed in the given order).
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            return Self { n, mean: f64::NAN, ci95: f64::NAN };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        if n < 2 {
            return Self { n, mean, ci95: f64::NAN };
        }
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        Self { n, mean, ci95: student_t975(n - 1) * (var / n as f64).sqrt() }
    }
}

/// The 0.975 quantile of Student's t with `dof` degrees of freedom: the standard table to 10
/// degrees of freedom, beyond it the Cornish-Fisher expansion about the normal quantile (within
/// 1e-3 of the tables there).
pub fn student_t975(dof: usize) -> f64 {
    const TABLE: [f64; 11] =
        [f64::NAN, 12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281];
    match dof {
        0..=10 => TABLE[dof],
        _ => {
            let (z, v) = (1.959_963_984_540_054_f64, dof as f64);
            z + (z.powi(3) + z) / (4.0 * v)
                + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
                + (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / (384.0 * v.powi(3))
        }
    }
}

/// One condition and controller over the seeds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// The condition.
    pub condition: String,
    /// The controller's name in tables.
    pub controller: String,
    /// Flights recorded.
    pub flights: usize,
    /// Of which crashed.
    pub crashed: usize,
    /// Of which the failsafe landed (neither crashed nor in the statistics, which are over the
    /// flights that tracked to the end).
    #[serde(default)]
    pub landed: usize,
    /// Of which the failsafe took over but the flight ended before touchdown.
    #[serde(default)]
    pub failsafe_airborne: usize,
    /// Mean of the x, y, z MAEs, m.
    pub position_mae_m: Stat,
    /// Mean of the roll, pitch, yaw MAEs, rad.
    pub attitude_mae_rad: Stat,
    /// The largest position error of any axis over every flight that did not crash, m.
    pub max_position_error_m: f64,
    /// Rotor energy, J.
    pub energy_j: Stat,
    /// The largest rotor speed of a flight, rad/s.
    pub max_rotor_speed_rad_s: Stat,
    /// Time saturated, s.
    pub saturated_s: Stat,
    /// RMS of the estimator's position error, m (absent with the truth in the loop).
    pub estimate_position_rms_m: Option<Stat>,
    /// Position MAE over the same controller's in the reference condition.
    pub position_vs_reference: Option<f64>,
    /// Attitude MAE over the same controller's in the reference condition.
    pub attitude_vs_reference: Option<f64>,
}

/// The report of a study directory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// The reference condition (the study's first).
    pub reference: String,
    /// Conditions in study order.
    pub conditions: Vec<String>,
    /// Controllers in study order (names).
    pub controllers: Vec<String>,
    /// Every cell, condition-major.
    pub cells: Vec<Cell>,
    /// Flights the study lists but the directory does not hold.
    pub missing: usize,
    /// The PINN trainings: name and status.
    pub pinns: Vec<(String, String)>,
}

/// The name of a controller in tables.
pub fn controller_name(c: &ControllerId) -> String {
    match c {
        ControllerId::Baseline(n) => n.clone(),
        ControllerId::Pinn { optimizer, cascade } => format!("PINN ({}) in {cascade}", optimizer.label()),
    }
}

/// Aggregates the records of a study. `conditions` and `controllers` give the order (from
/// [`super::Study`]); records of conditions not listed are ignored.
pub fn build(
    conditions: &[String],
    controllers: &[ControllerId],
    seeds: usize,
    pinns: &[PinnRecord],
    flights: &[FlightRecord],
) -> Report {
    let mut cells = Vec::new();
    let mut missing = 0;
    for cond in conditions {
        for ctl in controllers {
            let recs: Vec<&FlightRecord> =
                flights.iter().filter(|r| &r.condition == cond && &r.controller == ctl).collect();
            let untrained = matches!(ctl, ControllerId::Pinn { optimizer, .. } if !pinns.iter().any(|p| p.optimizer == *optimizer && p.row.trained()));
            if !untrained {
                missing += seeds.saturating_sub(recs.len());
            }
            let ok: Vec<&FlightRecord> =
                recs.iter().copied().filter(|r| r.outcome == FlightOutcome::Ok).collect();
            let metric = |f: &dyn Fn(&FlightRecord) -> f64| -> Vec<f64> { ok.iter().map(|r| f(r)).collect() };
            let m = |r: &FlightRecord| r.metrics.expect("a flight that did not crash has metrics");
            let est: Vec<f64> = ok.iter().filter_map(|r| r.estimation.map(|e| e.position_rms_m)).collect();
            cells.push(Cell {
                condition: cond.clone(),
                controller: controller_name(ctl),
                flights: recs.len(),
                crashed: recs.iter().filter(|r| r.outcome == FlightOutcome::Crashed).count(),
                landed: recs.iter().filter(|r| r.outcome == FlightOutcome::Landed).count(),
                failsafe_airborne: recs
                    .iter()
                    .filter(|r| r.outcome == FlightOutcome::FailsafeAirborne)
                    .count(),
                position_mae_m: Stat::of(&metric(&|r| m(r).position_mae())),
                attitude_mae_rad: Stat::of(&metric(&|r| m(r).attitude_mae())),
                max_position_error_m: metric(&|r| m(r).max_position_axis_error())
                    .into_iter()
                    .fold(f64::NAN, f64::max),
                energy_j: Stat::of(&metric(&|r| m(r).rotors.energy_j)),
                max_rotor_speed_rad_s: Stat::of(&metric(&|r| m(r).rotors.max_speed_rad_s)),
                saturated_s: Stat::of(&metric(&|r| m(r).rotors.saturated_s)),
                estimate_position_rms_m: (!est.is_empty()).then(|| Stat::of(&est)),
                position_vs_reference: None,
                attitude_vs_reference: None,
            });
        }
    }
    let reference = conditions.first().cloned().unwrap_or_default();
    let refs: Vec<(String, f64, f64)> = cells
        .iter()
        .filter(|c| c.condition == reference)
        .map(|c| (c.controller.clone(), c.position_mae_m.mean, c.attitude_mae_rad.mean))
        .collect();
    for c in &mut cells {
        if let Some((_, p, a)) = refs.iter().find(|r| r.0 == c.controller) {
            c.position_vs_reference = Some(c.position_mae_m.mean / p).filter(|v| v.is_finite());
            c.attitude_vs_reference = Some(c.attitude_mae_rad.mean / a).filter(|v| v.is_finite());
        }
    }
    Report {
        reference,
        conditions: conditions.to_vec(),
        controllers: controllers.iter().map(controller_name).collect(),
        cells,
        missing,
        pinns: pinns
            .iter()
            .map(|p| (format!("PINN ({})", p.optimizer.label()), p.row.status.clone()))
            .collect(),
    }
}

fn pm(s: &Stat, scale: f64, digits: usize) -> String {
    if s.n == 0 {
        "-".into()
    } else if s.ci95.is_nan() {
        format!("{:.*}", digits, s.mean * scale)
    } else {
        format!("{:.*} ± {:.*}", digits, s.mean * scale, digits, s.ci95 * scale)
    }
}

fn ratio(r: Option<f64>) -> String {
    r.map_or("-".into(), |v| if v >= 10.0 { format!("{v:.0}x") } else { format!("{v:.2}x") })
}

impl Report {
    /// The tables in Markdown: one row per condition and controller.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        if self.missing > 0 {
            s += &format!("**{} flights of the study are missing from the directory.**\n\n", self.missing);
        }
        for (name, status) in &self.pinns {
            // A trained PINN's status starts with `ok` (notes may follow: back-offs, L-BFGS).
            if !status.starts_with("ok") {
                s += &format!("{name} was not flown: {status}\n\n");
            }
        }
        s += &format!(
            "Mean ± 95 % confidence half-width over the seeds that did not crash; `vs {}`: the ratio of the \
             mean MAE to the same controller's in `{}`.\n\n",
            self.reference, self.reference
        );
        s += "| condition | controller | crashed | position MAE (cm) | attitude MAE (mrad) | max position error (cm) | energy (J) | largest rotor speed (rad/s) | saturated (s) | estimate position RMS (cm) | position vs ref | attitude vs ref |\n";
        s += "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
        for c in &self.cells {
            s += &format!(
                "| {} | {} | {}/{}{} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                c.condition,
                c.controller,
                c.crashed,
                c.flights,
                match (c.landed, c.failsafe_airborne) {
                    (0, 0) => String::new(),
                    (l, 0) => format!(" (landed {l})"),
                    (l, a) => format!(" (landed {l}, failsafe airborne at the end {a})"),
                },
                pm(&c.position_mae_m, 100.0, 3),
                pm(&c.attitude_mae_rad, 1000.0, 2),
                if c.max_position_error_m.is_nan() {
                    "-".into()
                } else {
                    format!("{:.2}", c.max_position_error_m * 100.0)
                },
                pm(&c.energy_j, 1.0, 0),
                pm(&c.max_rotor_speed_rad_s, 1.0, 0),
                pm(&c.saturated_s, 1.0, 3),
                c.estimate_position_rms_m.as_ref().map_or("-".into(), |e| pm(e, 100.0, 2)),
                ratio(c.position_vs_reference),
                ratio(c.attitude_vs_reference),
            );
        }
        s
    }

    /// The cells as CSV (SI units).
    pub fn csv(&self) -> String {
        let mut s = String::from(
            "condition,controller,flights,crashed,position_mae_m,position_mae_ci95_m,attitude_mae_rad,attitude_mae_ci95_rad,max_position_error_m,energy_j,energy_ci95_j,max_rotor_speed_rad_s,saturated_s,estimate_position_rms_m,position_vs_reference,attitude_vs_reference,landed\n",
        );
        let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:?}"));
        for c in &self.cells {
            s += &format!(
                "\"{}\",\"{}\",{},{},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{:?},{},{},{},{}\n",
                c.condition,
                c.controller,
                c.flights,
                c.crashed,
                c.position_mae_m.mean,
                c.position_mae_m.ci95,
                c.attitude_mae_rad.mean,
                c.attitude_mae_rad.ci95,
                c.max_position_error_m,
                c.energy_j.mean,
                c.energy_j.ci95,
                c.max_rotor_speed_rad_s.mean,
                c.saturated_s.mean,
                opt(c.estimate_position_rms_m.map(|e| e.mean)),
                opt(c.position_vs_reference),
                opt(c.attitude_vs_reference),
                c.landed,
            );
        }
        s
    }

    /// The study at a glance: one small panel per condition (four to a row), in each the
    /// position MAE of every controller on a log axis shared by all panels, the mean over the
    /// flights that tracked to the end with its 95 % interval as a whisker (a hollow circle: some
    /// seeds crashed); a controller none of whose flights did is a cross at the right edge if
    /// some crashed and a triangle if the failsafe landed some.
    pub fn summary_figure(&self) -> Result<String, FigureError> {
        let panels: Vec<IntervalPanel> = self
            .conditions
            .iter()
            .map(|cond| IntervalPanel {
                caption: cond.clone(),
                quantity: 0,
                marks: self
                    .controllers
                    .iter()
                    .map(|ctl| {
                        let c = self.cells.iter().find(|c| &c.condition == cond && &c.controller == ctl)?;
                        let s = c.position_mae_m;
                        Some(IntervalMark {
                            mean: if s.n == 0 { f64::NAN } else { s.mean },
                            ci95: s.ci95,
                            failed: c.crashed > 0,
                            landed: c.landed + c.failsafe_airborne > 0,
                        })
                    })
                    .collect(),
            })
            .collect();
        interval_figure(
            "the study's summary figure",
            "position MAE (m) per condition: mean over the flights that tracked to the end, 95 % interval; hollow: some seeds crashed; a cross: none tracked, some crashed; a triangle: the failsafe landed some",
            &self.controllers,
            4,
            &panels,
        )
    }

    /// The figure of one sweep: position and attitude MAE against the swept value, one line per
    /// controller with its 95 % interval as a band, log scale. `points[i] = (condition, value)`.
    pub fn sweep_figure(
        &self,
        title: &str,
        x_label: &str,
        points: &[(String, f64)],
    ) -> Result<String, FigureError> {
        let e = |m: &dyn std::fmt::Debug| FigureError { figure: "a sweep figure", message: format!("{m:?}") };
        let mut svg = String::new();
        {
            // The files tuned in the ideal world and those tuned for the realistic conditions in
            // rows of their own: at most about six lines a panel, the y axes shared per quantity.
            let groups: Vec<bool> = [false, true]
                .into_iter()
                .filter(|g| self.controllers.iter().any(|c| tuned_for_realistic(c) == *g))
                .collect();
            let height = 60 + 460 * groups.len().max(1) as u32;
            let root = SVGBackend::with_string(&mut svg, (1400, height)).into_drawing_area();
            root.fill(&WHITE).map_err(|x| e(&x))?;
            let title = format!("{title} (hollow circles: some seeds crashed, the mean is over the others)");
            let root = root.titled(&title, ("sans-serif", 22)).map_err(|x| e(&x))?;
            let panels = root.split_evenly((groups.len().max(1), 2));
            let (x0, x1) =
                points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| (a.min(p.1), b.max(p.1)));
            let pad = ((x1 - x0) * 0.05).max(1e-6);
            for (idx, panel) in panels.iter().enumerate() {
                let k = idx % 2;
                let realistic = groups.get(idx / 2).copied().unwrap_or(false);
                let label = if k == 0 { "position MAE (m)" } else { "attitude MAE (rad)" };
                let pick = |c: &Cell| if k == 0 { c.position_mae_m } else { c.attitude_mae_rad };
                // Each controller's points with flights that did not crash (hollow: some crashed).
                let lines: Vec<(String, Vec<Band>)> = self
                    .controllers
                    .iter()
                    .map(|ctl| {
                        let pts = points
                            .iter()
                            .filter_map(|(cond, v)| {
                                let c = self
                                    .cells
                                    .iter()
                                    .find(|c| &c.condition == cond && &c.controller == ctl)?;
                                let s = pick(c);
                                (s.n > 0 && s.mean > 0.0).then(|| {
                                    let h = if s.ci95.is_nan() { 0.0 } else { s.ci95 };
                                    Band {
                                        value: *v,
                                        lo: (s.mean - h).max(s.mean * 0.1),
                                        mean: s.mean,
                                        hi: s.mean + h,
                                        some_crashed: c.crashed > 0,
                                    }
                                })
                            })
                            .collect();
                        (ctl.clone(), pts)
                    })
                    .collect();
                let all = lines.iter().flat_map(|l| l.1.iter().flat_map(|p| [p.lo, p.hi]));
                let (lo, hi) = all.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                let (lo, hi) = if lo.is_finite() { (lo / 1.5, hi * 1.5) } else { (1e-6, 1.0) };
                let caption = if realistic {
                    "files tuned for the realistic conditions"
                } else {
                    "files tuned in the ideal world"
                };
                let mut chart = ChartBuilder::on(panel)
                    .caption(caption, ("sans-serif", 15))
                    .margin(12)
                    .x_label_area_size(40)
                    .y_label_area_size(70)
                    .build_cartesian_2d((x0 - pad)..(x1 + pad), (lo..hi).log_scale())
                    .map_err(|x| e(&x))?;
                chart.configure_mesh().x_desc(x_label).y_desc(label).draw().map_err(|x| e(&x))?;
                // Members of a family already drawn in this panel (a later one a darker shade).
                let mut drawn_families: Vec<Option<&str>> = Vec::new();
                for (i, (name, pts)) in lines.iter().enumerate() {
                    if tuned_for_realistic(name) != realistic {
                        continue;
                    }
                    // The controller's colour of every figure; the files tuned for the realistic
                    // conditions dashed beside their ideal-world siblings.
                    let fam = crate::figures::family(name);
                    let earlier = drawn_families.iter().filter(|f| fam.is_some() && **f == fam).count();
                    drawn_families.push(fam);
                    let color = crate::figures::shade(crate::figures::family_color(name, i), earlier);
                    let dashed = realistic;
                    let mut band: Vec<(f64, f64)> = pts.iter().map(|p| (p.value, p.hi)).collect();
                    band.extend(pts.iter().rev().map(|p| (p.value, p.lo)));
                    if band.len() >= 3 {
                        chart
                            .draw_series(std::iter::once(Polygon::new(band, color.mix(0.15))))
                            .map_err(|x| e(&x))?;
                    }
                    let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.value, p.mean)).collect();
                    let drawn = if dashed {
                        chart.draw_series(DashedLineSeries::new(line, 6, 4, color.stroke_width(2)))
                    } else {
                        chart.draw_series(LineSeries::new(line, color.stroke_width(2)))
                    };
                    drawn.map_err(|x| e(&x))?.label(name.clone()).legend(move |(x, y)| {
                        let style = color.stroke_width(2);
                        // A dashed key: two dashes; a solid one: the second dash joins the first.
                        let gap = if dashed { 12 } else { 7 };
                        EmptyElement::at((x, y))
                            + PathElement::new(vec![(0, 0), (7, 0)], style)
                            + PathElement::new(vec![(gap, 0), (20, 0)], style)
                    });
                    chart
                        .draw_series(pts.iter().map(|p| {
                            let style = if p.some_crashed { color.stroke_width(2) } else { color.filled() };
                            Circle::new((p.value, p.mean), if p.some_crashed { 6 } else { 3 }, style)
                        }))
                        .map_err(|x| e(&x))?;
                }
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.8))
                    .border_style(BLACK)
                    .position(SeriesLabelPosition::UpperLeft)
                    .draw()
                    .map_err(|x| e(&x))?;
            }
            root.present().map_err(|x| e(&x))?;
        }
        Ok(svg)
    }
}

/// One point of a sweep figure's line.
#[derive(Debug, Clone, Copy)]
struct Band {
    value: f64,
    lo: f64,
    mean: f64,
    hi: f64,
    /// Some seeds crashed: the mean is over the survivors (drawn hollow).
    some_crashed: bool,
}

/// A sweep of a study file: its name, the x axis label, and `(condition, value)` per point.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoints {
    /// The sweep's name.
    pub name: String,
    /// The x axis label.
    pub label: &'static str,
    /// `(condition name, value)` per point.
    pub points: Vec<(String, f64)>,
}

/// The sweeps of a study, each with the conditions that stand for its points.
pub fn sweeps(study: &Study) -> Vec<SweepPoints> {
    study
        .config()
        .sweep
        .iter()
        .map(|s| SweepPoints {
            name: s.name.clone(),
            label: s.parameter.label(),
            points: study
                .conditions()
                .iter()
                .filter_map(|c| {
                    c.sweep.as_ref().filter(|(n, _)| *n == s.name).map(|(_, v)| (c.name.clone(), *v))
                })
                .collect(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_quantiles_match_the_tables() {
        // t(0.975) from the standard tables.
        for (dof, t) in [
            (1, 12.706),
            (3, 3.182),
            (10, 2.228),
            (11, 2.201),
            (15, 2.131),
            (19, 2.093),
            (30, 2.042),
            (1000, 1.962),
        ] {
            assert!((student_t975(dof) - t).abs() < 1e-3, "dof {dof}: {} vs {t}", student_t975(dof));
        }
    }

    #[test]
    fn stat_of_a_known_sample() {
        // 1, 2, 3: mean 2, s = 1, half-width t(2) / sqrt(3).
        let s = Stat::of(&[1.0, 2.0, 3.0]);
        assert_eq!(s.mean, 2.0);
        assert!((s.ci95 - 4.3027 / 3f64.sqrt()).abs() < 1e-12);
        assert!(Stat::of(&[1.0]).ci95.is_nan());
        assert!(Stat::of(&[]).mean.is_nan());
    }
}
