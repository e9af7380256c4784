//! The grid report's figures: the summary of every cell (position and attitude error per model
//! and network, 95 % intervals over the seeds, failed runs marked), the error time series of each
//! table's models (the paper's Figures 6-9) and the best PID-type and PINN flights (Figures 4, 5).

use std::collections::BTreeMap;
use std::path::PathBuf;

use control_pid::FlatModel;
use quad_dynamics::{Trajectory, Vehicle};

use flight::replay::read_trajectory_csv;

use super::paper::TABLE_PAIRS;
use super::report::{Aggregate, Stat};
use super::{Cell, GridConfig, GridError, RunRecord, Unit};
use crate::figures::{
    IntervalMark, IntervalPanel, Series, errors_figure, interval_figure, path_figure, states_figure,
};

/// Every model of the grid at a glance: a row per baseline and per optimizer in each panel; a
/// row of panels per network (activation, depth) in the grid's order, a pair of columns
/// (position, attitude MAE) per hyperparameter kind; the mean over the seeds that flew with its 95 % interval; a row whose runs all
/// diverged, found no stable rate, failed in flight or plateaued is a cross. The baselines do not
/// depend on the network: they are the same in every pair, the yardstick of each.
pub(super) fn summary_figure(
    cfg: &GridConfig,
    order: &[Cell],
    cells: &BTreeMap<Cell, Aggregate>,
    baselines: &[Aggregate],
) -> Result<String, GridError> {
    let optimizers = &cfg.grid.optimizers;
    let mut names: Vec<String> = baselines.iter().map(|b| b.model.clone()).collect();
    names.extend(optimizers.iter().map(|o| format!("PINN ({})", o.label())));
    let mark = |agg: &Aggregate, stat: Option<Stat>| {
        let failed = agg.flown < agg.found;
        Some(match stat {
            Some(s) => IntervalMark { mean: s.mean, ci95: s.ci95(agg.flown), failed, landed: false },
            None => IntervalMark { mean: f64::NAN, ci95: f64::NAN, failed: agg.found > 0, landed: false },
        })
    };
    // A row of panels per network, a pair of columns (position, attitude) per hyperparameter kind.
    let mut networks: Vec<(&str, usize)> = Vec::new();
    for c in order {
        if !networks.contains(&(c.activation.as_str(), c.depth)) {
            networks.push((c.activation.as_str(), c.depth));
        }
    }
    let mut panels = Vec::new();
    for &(activation, depth) in &networks {
        for &hyper in &cfg.grid.hyper {
            for (quantity, what) in [(0, "position MAE (m)"), (1, "attitude MAE (rad)")] {
                let pick = |a: &Aggregate| if quantity == 0 { a.position_mae } else { a.attitude_mae };
                let mut marks: Vec<Option<IntervalMark>> =
                    baselines.iter().map(|b| mark(b, pick(b))).collect();
                marks.extend(optimizers.iter().map(|&optimizer| {
                    let cell = Cell { activation: activation.to_string(), depth, optimizer, hyper };
                    cells.get(&cell).and_then(|a| mark(a, pick(a)))
                }));
                let caption = format!("{activation} x{depth}, {} hyperparameters: {what}", hyper.name());
                panels.push(IntervalPanel { caption, quantity, marks });
            }
        }
    }
    Ok(interval_figure(
        "the grid's summary figure",
        "mean over the seeds that flew, 95 % interval; hollow: some seeds diverged or failed; a cross: none flew",
        &names,
        2 * cfg.grid.hyper.len(),
        &panels,
    )?)
}

/// Figures 6-9 (every model's errors in the cells of each table pair and hyperparameter kind) and
/// Figures 4 and 5 (the best PID-type and the best PINN flight), from the first seed's
/// trajectories; each file is read once.
pub(super) fn path_figures(
    cfg: &GridConfig,
    vehicle: &Vehicle,
    units: &[Unit],
    baselines: &[Aggregate],
    runs: &BTreeMap<String, RunRecord>,
    trajectories: &BTreeMap<String, PathBuf>,
) -> Result<Vec<(String, String)>, GridError> {
    let path = flight::trajectory::Path::new(&cfg.trajectory).map_err(flight::RunError::from)?;
    let model = FlatModel::of(vehicle);
    let load = |id: &str| -> Result<Option<Trajectory>, GridError> {
        let Some(f) = trajectories.get(id) else { return Ok(None) };
        let text = std::fs::read_to_string(f)?;
        read_trajectory_csv(&text, &f.display().to_string())
            .map(Some)
            .map_err(|e| GridError::Corrupt { file: f.clone(), message: e.to_string() })
    };
    let xy = |m: Option<flight::Metrics>| m.map_or(f64::INFINITY, |m| m.axes[0].mae + m.axes[1].mae);
    // The baselines' flights: (model, x + y MAE, trajectory).
    let mut base = Vec::new();
    for (u, agg) in units.iter().filter(|u| matches!(u, Unit::Baseline(_))).zip(baselines) {
        if let Some(t) = load(&u.id())? {
            let mae = agg.metrics.map_or(f64::INFINITY, |m| m[0][0].mean + m[0][1].mean);
            base.push((agg.model.clone(), mae, t));
        }
    }
    let best_base = base.iter().min_by(|a, b| a.1.total_cmp(&b.1));
    let mut figures = Vec::new();
    let mut best_pinn: Option<(f64, String, Trajectory)> = None;
    for &hyper in &cfg.grid.hyper {
        for (k, pair) in TABLE_PAIRS.iter().enumerate() {
            let mut pinns = Vec::new();
            for &optimizer in &cfg.grid.optimizers {
                let cell =
                    Cell { activation: pair.activation.name().into(), depth: pair.depth, optimizer, hyper };
                let id = Unit::Pinn { cell, seed: cfg.run.seed }.id();
                if let Some(t) = load(&id)? {
                    pinns.push((optimizer, xy(runs[&id].row.metrics), t));
                }
            }
            if pinns.is_empty() {
                continue;
            }
            let names: Vec<String> = pinns.iter().map(|p| format!("PINN ({})", p.0.label())).collect();
            // The best baseline beside the table's PINNs: at most six series a panel.
            let series: Vec<Series> = best_base
                .iter()
                .map(|(n, _, t)| Series::new(n, t))
                .chain(pinns.iter().zip(&names).map(|((_, _, t), n)| Series::new(n, t)))
                .collect();
            let name = format!(
                "fig{}_errors_{}_d{}_{}.svg",
                6 + k,
                pair.activation.name(),
                pair.depth,
                hyper.name()
            );
            figures.push((name, errors_figure(&path, &model, &series)?));
            for (optimizer, mae, t) in pinns {
                if best_pinn.as_ref().is_none_or(|b| mae < b.0) {
                    best_pinn = Some((mae, format!("PINN ({}), {}", optimizer.label(), hyper.name()), t));
                }
            }
        }
    }
    if let (Some((name, _, bt)), Some((_, pname, pt))) = (best_base, &best_pinn) {
        let series = [Series::new(name, bt), Series::new(pname, pt)];
        figures.push(("fig4_path.svg".into(), path_figure(&path, &series)?));
        figures.push(("fig5_states.svg".into(), states_figure(&path, &model, &series)?));
    }
    Ok(figures)
}
