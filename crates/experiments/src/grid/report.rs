//! The report of an ablation grid (`cargo xtask report DIR...`): the paper's Tables 1-8 made
//! from our runs (mean and sample standard deviation over seeds, diverged runs counted as such)
//! with the paper's numbers beside ours, an overview of every cell, the stability sweeps, the
//! paper's claims against our figures, and Figures 4-9.
//!
//! Several directories (the shards of one grid) are merged; they must hold the same grid.

use std::collections::BTreeMap;
use std::path::{Path as FsPath, PathBuf};

use quad_dynamics::Vehicle;
use serde::Serialize;

use flight::AXES;
use flight::config::RunOptimizer;

use super::figures::{path_figures, summary_figure};
use super::paper::{PaperRow, SCALES, TABLE_PAIRS, TablePair, paper_rows};
use super::{Cell, Grid, GridConfig, GridError, Hyper, RunRecord, SweepRecord, Unit, load};
use crate::bench::Outcome;
use crate::store::write_bytes;

/// Mean and spread of one number over the seeds of a cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stat {
    /// Mean over the runs that flew.
    pub mean: f64,
    /// Sample standard deviation (0 for one run).
    pub sd: f64,
}

impl Stat {
    fn of(v: &[f64]) -> Option<Self> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var =
            if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
        Some(Self { mean, sd: var.sqrt() })
    }

    /// Half-width of the 95 % interval of the mean of `n` runs (Student's; NaN below two).
    pub fn ci95(&self, n: usize) -> f64 {
        if n < 2 {
            f64::NAN
        } else {
            crate::robust::report::student_t975(n - 1) * self.sd / (n as f64).sqrt()
        }
    }
}

/// One row of our tables: a baseline or a PINN cell over its seeds.
#[derive(Debug, Clone, Serialize)]
pub struct Aggregate {
    /// `PID (pid-tuned)`, `PINN (Adam)`, ...
    pub model: String,
    /// The cell (PINN rows).
    pub cell: Option<Cell>,
    /// Runs expected (seeds, or 1 for a baseline).
    pub expected: usize,
    /// Runs found.
    pub found: usize,
    /// Runs found that flew (the metrics' sample).
    pub flown: usize,
    /// Outcomes of the runs found, by kind.
    pub outcomes: BTreeMap<Outcome, usize>,
    /// Epochs at which the diverged runs diverged.
    pub diverged_at: Vec<usize>,
    /// Epochs of the first back-off of the runs that backed off (whatever their outcome).
    pub backed_off_at: Vec<usize>,
    /// The learning rates used.
    pub lrs: Vec<f64>,
    /// `[metric][axis]`: MAE, MSE, ISE of x, y, z, roll, pitch, yaw over the flown runs.
    pub metrics: Option<[[Stat; 6]; 3]>,
    /// Per run the mean of the x, y, z MAEs, m, over the flown runs.
    pub position_mae: Option<Stat>,
    /// Per run the mean of the roll, pitch, yaw MAEs, rad, over the flown runs.
    pub attitude_mae: Option<Stat>,
    /// Plan position MAE, m, over the flown runs (PINN rows).
    pub plan_position_mae: Option<Stat>,
    /// Training plus flight wall time, s.
    pub time_s: Option<Stat>,
}

impl Aggregate {
    fn of(model: String, cell: Option<Cell>, expected: usize, runs: &[&RunRecord]) -> Self {
        let mut outcomes = BTreeMap::new();
        let mut diverged_at = Vec::new();
        let mut backed_off_at = Vec::new();
        let mut lrs = Vec::new();
        for r in runs {
            if let Some(&(epoch, _)) = r.row.backoffs.first() {
                backed_off_at.push(epoch);
            }
            *outcomes.entry(r.row.outcome).or_insert(0) += 1;
            if r.row.outcome == Outcome::Diverged {
                diverged_at.push(r.row.epochs_run);
            }
            if let Some(lr) = r.row.lr.filter(|lr| !lrs.contains(lr)) {
                lrs.push(lr);
            }
        }
        diverged_at.sort_unstable();
        backed_off_at.sort_unstable();
        // The means are over the runs that trained and flew: a plateau (a hover plan) is counted,
        // like a divergence, not averaged.
        let flown: Vec<_> = runs
            .iter()
            .filter(|r| r.row.outcome == Outcome::Ok)
            .filter_map(|r| r.row.metrics.map(|m| (r, m)))
            .collect();
        let metrics = (!flown.is_empty()).then(|| {
            std::array::from_fn(|k| {
                std::array::from_fn(|a| {
                    let v: Vec<f64> =
                        flown.iter().map(|(_, m)| [m.axes[a].mae, m.axes[a].mse, m.axes[a].ise][k]).collect();
                    Stat::of(&v).expect("non-empty")
                })
            })
        });
        let mean_of = |axes: std::ops::Range<usize>| {
            let v: Vec<f64> = flown
                .iter()
                .map(|(_, m)| m.axes[axes.clone()].iter().map(|a| a.mae).sum::<f64>() / axes.len() as f64)
                .collect();
            Stat::of(&v)
        };
        let plan: Vec<f64> = flown.iter().filter_map(|(r, _)| r.row.plan.map(|p| p.position_mae)).collect();
        let times: Vec<f64> = runs.iter().map(|r| r.row.timing.train_s + r.row.timing.flight_s).collect();
        Self {
            model,
            cell,
            expected,
            found: runs.len(),
            flown: flown.len(),
            outcomes,
            diverged_at,
            backed_off_at,
            lrs,
            metrics,
            position_mae: mean_of(0..3),
            attitude_mae: mean_of(3..6),
            plan_position_mae: Stat::of(&plan),
            time_s: Stat::of(&times),
        }
    }

    /// "3 ok", "3 diverged (epochs 2-3)", "1 of 3 missing", "3 ok (2 backed off, epochs 78-424)", ...
    fn status(&self) -> String {
        let epochs = |v: &[usize]| {
            let (lo, hi) = (v[0], v[v.len() - 1]);
            if lo == hi { format!("epoch {lo}") } else { format!("epochs {lo}-{hi}") }
        };
        let mut parts: Vec<String> = self
            .outcomes
            .iter()
            .map(|(k, n)| match k {
                Outcome::Diverged => format!("{n} diverged ({})", epochs(&self.diverged_at)),
                Outcome::NoStableRate => format!("{n} no stable lr"),
                Outcome::FlightFailed => format!("{n} flight failed"),
                Outcome::Plateau => format!("{n} plateau"),
                Outcome::Ok => format!("{n} ok"),
            })
            .collect();
        if self.found < self.expected {
            parts.push(format!("{} missing", self.expected - self.found));
        }
        let mut s = parts.join(", ");
        if !self.backed_off_at.is_empty() {
            s += &format!(" ({} backed off, {})", self.backed_off_at.len(), epochs(&self.backed_off_at));
        }
        s
    }
}

/// The report: Markdown, CSV, JSON and the figures (file name, SVG).
#[derive(Debug, Clone)]
pub struct Report {
    /// Every table, for a terminal or docs/reproduction.md.
    pub markdown: String,
    /// `model,hyper,activation,depth,optimizer,runs_ok,runs,metric,axis,mean,sd,paper`, values in SI units.
    pub csv: String,
    /// The aggregates and sweeps.
    pub json: serde_json::Value,
    /// Figures as (file name, SVG).
    pub figures: Vec<(String, String)>,
}

impl Report {
    /// Writes tables.md, tables.csv, tables.json and the figures into `dir`.
    pub fn write(&self, dir: &FsPath) -> std::io::Result<()> {
        write_bytes(&dir.join("tables.md"), self.markdown.as_bytes())?;
        write_bytes(&dir.join("tables.csv"), self.csv.as_bytes())?;
        let json = serde_json::to_vec_pretty(&self.json).map_err(std::io::Error::other)?;
        write_bytes(&dir.join("tables.json"), &json)?;
        for (name, svg) in &self.figures {
            write_bytes(&dir.join(name), svg.as_bytes())?;
        }
        // The page of it all, last: the tables, then the figures inline.
        use crate::html::{Block, Page, page, table_blocks};
        let mut blocks = table_blocks(&self.markdown, "Tables");
        blocks.extend(self.figures.iter().map(|(file, svg)| Block::Figure {
            file: file.clone(),
            caption: file.trim_end_matches(".svg").replace('_', " "),
            svg: svg.clone(),
        }));
        let count = |k: &str| self.json.get(k).map_or_else(|| "?".to_string(), |v| v.to_string());
        let provenance = [
            ("runs found", format!("{} of {}", count("runs_found"), count("runs_expected"))),
            ("grid", "the config of tables.json (\"grid\")".to_string()),
        ];
        let files = ["tables.md", "tables.csv", "tables.json"].map(String::from);
        let html = page(&Page {
            title: "quadpinn ablation grid",
            provenance: &provenance,
            blocks: &blocks,
            files: &files,
        });
        write_bytes(&dir.join("index.html"), html.as_bytes())?;
        Ok(())
    }
}

/// Four significant digits, or scientific notation far from 1.
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let e = v.abs().log10().floor() as i32;
    if !(-3..=4).contains(&e) { format!("{v:.2e}") } else { format!("{v:.*}", (3 - e).max(0) as usize) }
}

fn cell_text(s: &Stat, scale: f64, with_sd: bool) -> String {
    if with_sd { format!("{} ± {}", sig(s.mean / scale), sig(s.sd / scale)) } else { sig(s.mean / scale) }
}

/// Merges the result directories and builds every table and figure.
pub fn build(dirs: &[PathBuf]) -> Result<Report, GridError> {
    let mut cfg: Option<GridConfig> = None;
    let mut runs: BTreeMap<String, RunRecord> = BTreeMap::new();
    let mut sweeps: BTreeMap<String, SweepRecord> = BTreeMap::new();
    let mut trajectories: BTreeMap<String, PathBuf> = BTreeMap::new();
    for dir in dirs {
        let (c, r, s) = load(dir)?;
        match &cfg {
            Some(first) if *first != c => return Err(GridError::DifferentGrid { dir: dir.clone() }),
            Some(_) => {}
            None => cfg = Some(c),
        }
        for rec in r {
            let file = dir.join("trajectories").join(format!("{}.csv", rec.id));
            if file.exists() {
                trajectories.entry(rec.id.clone()).or_insert(file);
            }
            runs.entry(rec.id.clone()).or_insert(rec);
        }
        for rec in s {
            sweeps.entry(rec.key.id()).or_insert(rec);
        }
    }
    let cfg = cfg.ok_or_else(|| std::io::Error::other("no result directory given"))?;
    let read = |c: &str| if c.ends_with(".toml") { std::fs::read_to_string(c).ok() } else { None };
    let vehicle_text = crate::grid::dir_vehicle(&dirs[0])?;
    for dir in &dirs[1..] {
        if crate::grid::dir_vehicle(dir)? != vehicle_text {
            return Err(GridError::DifferentVehicle { dir: dir.clone() });
        }
    }
    let vehicle = Vehicle::from_toml(&vehicle_text)?;
    let grid = Grid::new(cfg.clone(), vehicle.clone(), &read)?;
    let units = grid.units();
    let g = &cfg.grid;

    // Aggregates: the baselines, then every cell.
    let mut baselines = Vec::new();
    let mut cells: BTreeMap<Cell, Aggregate> = BTreeMap::new();
    let mut by_cell: BTreeMap<Cell, Vec<&RunRecord>> = BTreeMap::new();
    for u in &units {
        let rec = runs.get(&u.id());
        match u {
            Unit::Baseline(name) => {
                let found: Vec<&RunRecord> = rec.into_iter().collect();
                let model =
                    found.first().map_or_else(|| format!("baseline ({name})"), |r| r.row.model.clone());
                baselines.push(Aggregate::of(model, None, 1, &found));
            }
            Unit::Pinn { cell, .. } => {
                let v = by_cell.entry(cell.clone()).or_default();
                v.extend(rec);
            }
        }
    }
    for c in by_cell.keys().cloned().collect::<Vec<_>>() {
        let found = &by_cell[&c];
        let model = format!("PINN ({})", c.optimizer.label());
        cells.insert(c.clone(), Aggregate::of(model, Some(c.clone()), g.seeds, found));
    }
    // Cells listed in the grid's order (units() order), not BTreeMap order.
    let mut order: Vec<Cell> = Vec::new();
    for u in &units {
        if let Unit::Pinn { cell, .. } = u
            && !order.contains(cell)
        {
            order.push(cell.clone());
        }
    }

    let paper = paper_rows();
    let missing = units.iter().filter(|u| !runs.contains_key(&u.id())).count();
    let mut md = String::new();
    md += &format!(
        "# Ablation report\n\nGrid: {} activations x {} depths (width {}) x {} optimizers x {} x {} seeds, {} epochs, N = {}; \
         {} of {} runs found{}. Our numbers are mean ± sample standard deviation over the seeds that flew; \
         the rows marked *paper* are the paper's printed values, in the same units.\n\n",
        g.activations.len(),
        g.depths.len(),
        g.width,
        g.optimizers.len(),
        g.hyper.iter().map(|h| h.name()).collect::<Vec<_>>().join("/"),
        g.seeds,
        cfg.run.epochs,
        cfg.run.points,
        units.len() - missing,
        units.len(),
        if missing > 0 {
            format!(" ({missing} missing: run the grid again with --resume)")
        } else {
            String::new()
        },
    );
    let mut csv =
        String::from("model,hyper,activation,depth,optimizer,runs_ok,runs,metric,axis,mean,sd,paper\n");

    // Tables 1-8 for each hyperparameter kind.
    for &hyper in &g.hyper {
        for pair in TABLE_PAIRS {
            let activation = pair.activation.name();
            if !g.activations.iter().any(|a| a == activation) || !g.depths.contains(&pair.depth) {
                continue;
            }
            for (half, table) in [(0usize, pair.positions), (1, pair.angles)] {
                md += &table_md(table, half, hyper, &pair, g.width, &baselines, &order, &cells, &paper);
            }
        }
    }
    for agg in baselines.iter().chain(order.iter().map(|c| &cells[c])) {
        csv_rows(&mut csv, agg, &paper);
    }

    md += &overview_md(&order, &cells, &baselines);
    md += &claims_md(g.hyper.as_slice(), &order, &cells, &baselines, &paper);
    md += &sweeps_md(&sweeps);

    let mut figures = vec![("summary.svg".to_string(), summary_figure(&cfg, &order, &cells, &baselines)?)];
    figures.extend(path_figures(&cfg, &vehicle, &units, &baselines, &runs, &trajectories)?);
    md += "\n## Figures\n\n";
    for (name, _) in &figures {
        md += &format!("- {name}\n");
    }

    let json = serde_json::json!({
        "grid": cfg,
        "runs_found": units.len() - missing,
        "runs_expected": units.len(),
        "baselines": baselines,
        "cells": order.iter().map(|c| &cells[c]).collect::<Vec<_>>(),
        "sweeps": sweeps.values().collect::<Vec<_>>(),
    });
    Ok(Report { markdown: md, csv, json, figures })
}

fn paper_row<'a>(paper: &'a [PaperRow], table: u8, model: &str) -> Option<&'a PaperRow> {
    paper.iter().find(|r| r.table == table && r.model == model)
}

/// The kind of a baseline row as the paper names it (`PID`, `FOPID`), from `PID (pid-tuned)`.
fn kind(model: &str) -> &str {
    model.split(" (").next().unwrap_or(model)
}

#[allow(clippy::too_many_arguments)]
fn table_md(
    table: u8,
    half: usize,
    hyper: Hyper,
    pair: &TablePair,
    width: usize,
    baselines: &[Aggregate],
    order: &[Cell],
    cells: &BTreeMap<Cell, Aggregate>,
    paper: &[PaperRow],
) -> String {
    let axes = &AXES[3 * half..3 * half + 3];
    let sc = SCALES[half];
    let units =
        if half == 0 { ["x1e-2 m", "x1e-3 m^2", "m^2 s"] } else { ["x1e-2 rad", "x1e-2 rad^2", "rad^2 s"] };
    let what = if half == 0 { "positions" } else { "Euler angles" };
    let mut s = format!(
        "## Table {table} ({} cells): {what}, {}, {} x {width}\n\n| model | {} | time s | runs |\n|{}\n",
        hyper.name(),
        pair.activation.name(),
        pair.depth,
        ["MAE", "MSE", "ISE"]
            .iter()
            .zip(units)
            .flat_map(|(m, u)| axes.iter().map(move |a| format!("{m} {a} ({u})")))
            .collect::<Vec<_>>()
            .join(" | "),
        " --- |".repeat(12)
    );
    let ours = |agg: &Aggregate| {
        let cellv: Vec<String> = match &agg.metrics {
            Some(m) => (0..3)
                .flat_map(|k| (0..3).map(move |a| (k, a)))
                .map(|(k, a)| cell_text(&m[k][3 * half + a], sc[k], agg.flown > 1))
                .collect(),
            None => vec!["-".into(); 9],
        };
        let time = agg.time_s.map_or("-".into(), |t| format!("{:.1}", t.mean));
        format!("| {} | {} | {time} | {} |\n", agg.model, cellv.join(" | "), agg.status())
    };
    let theirs = |model: &str| {
        paper_row(paper, table, model).map(|p| {
            let v: Vec<String> =
                p.mae.iter().chain(&p.mse).chain(&p.ise).map(|v| format!("{v:.3}")).collect();
            format!("| *paper: {model}* | {} | {:.2} | |\n", v.join(" | "), p.time_s)
        })
    };
    for agg in baselines {
        s += &ours(agg);
        if let Some(row) = theirs(kind(&agg.model)) {
            s += &row;
        }
    }
    for c in order
        .iter()
        .filter(|c| c.hyper == hyper && c.activation == pair.activation.name() && c.depth == pair.depth)
    {
        let agg = &cells[c];
        s += &ours(agg);
        if let Some(row) = theirs(&agg.model) {
            s += &row;
        }
    }
    s.push('\n');
    s
}

fn csv_rows(csv: &mut String, agg: &Aggregate, paper: &[PaperRow]) {
    let (hyper, act, depth, opt) = match &agg.cell {
        Some(c) => (c.hyper.name(), c.activation.as_str(), c.depth.to_string(), c.optimizer.name()),
        None => ("", "", String::new(), ""),
    };
    let ok = agg.outcomes.get(&Outcome::Ok).copied().unwrap_or(0);
    let Some(m) = &agg.metrics else {
        *csv += &format!("\"{}\",{hyper},{act},{depth},{opt},{ok},{},,,,,\n", agg.model, agg.found);
        return;
    };
    // The paper's value in SI units, for the cells of its tables.
    let table_of = |half: usize| {
        let c = agg.cell.as_ref()?;
        let p = TABLE_PAIRS.iter().find(|p| p.activation.name() == c.activation && p.depth == c.depth)?;
        (c.hyper == Hyper::Paper).then_some(if half == 0 { p.positions } else { p.angles })
    };
    for (k, metric) in ["mae", "mse", "ise"].iter().enumerate() {
        for (a, axis) in AXES.iter().enumerate() {
            let half = a / 3;
            let theirs = table_of(half)
                .and_then(|t| paper_row(paper, t, &agg.model))
                .map(|p| [p.mae, p.mse, p.ise][k][a % 3] * SCALES[half][k])
                .map_or(String::new(), |v| format!("{v:e}"));
            *csv += &format!(
                "\"{}\",{hyper},{act},{depth},{opt},{ok},{},{metric},{axis},{:e},{:e},{theirs}\n",
                agg.model, agg.found, m[k][a].mean, m[k][a].sd
            );
        }
    }
}

fn overview_md(order: &[Cell], cells: &BTreeMap<Cell, Aggregate>, baselines: &[Aggregate]) -> String {
    let mut s = String::from(
        "## Every cell\n\nMAE in units of 1e-2 (m, rad), mean over the seeds that flew; plan: the network's \
         position MAE against the reference (cm).\n\n| cell | lr | x | y | z | roll | pitch | yaw | plan cm | runs |\n|\
          --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    let row = |name: String, agg: &Aggregate| {
        let lr = agg.lrs.iter().map(|l| format!("{l:.1e}")).collect::<Vec<_>>().join(", ");
        let m: Vec<String> = match &agg.metrics {
            Some(m) => (0..6).map(|a| sig(m[0][a].mean * 100.0)).collect(),
            None => vec!["-".into(); 6],
        };
        let plan = agg.plan_position_mae.map_or("-".into(), |p| sig(p.mean * 100.0));
        format!("| {name} | {lr} | {} | {plan} | {} |\n", m.join(" | "), agg.status())
    };
    for agg in baselines {
        s += &row(agg.model.clone(), agg);
    }
    for c in order {
        let name = format!("{} {} x{} {} {}", c.hyper.name(), c.activation, c.depth, c.optimizer.label(), "");
        s += &row(name.trim_end().to_string(), &cells[c]);
    }
    s.push('\n');
    s
}

/// The paper's claim (PINN 25-35 % lower position and 30-44 % lower angle errors than PID, Tables
/// 1 and 2) against ours: the change of each PINN's MAE relative to PID and to PID+FF.
fn claims_md(
    hypers: &[Hyper],
    order: &[Cell],
    cells: &BTreeMap<Cell, Aggregate>,
    baselines: &[Aggregate],
    paper: &[PaperRow],
) -> String {
    let find = |k: &str| baselines.iter().find(|b| kind(&b.model) == k).and_then(|b| b.metrics);
    let Some(pid) = find("PID") else { return String::new() };
    let ff = find("PID+FF");
    let mut s = String::from(
        "## The paper's claim against ours (tanh, 6 hidden layers)\n\nChange of MAE against PID, per axis \
         (negative: the PINN is better; a factor where it is ten times worse or more). The paper claims -25 to \
         -35 % in position and -30 to -44 % in angle.\n\n\
         | model | x | y | z | roll | pitch | yaw | x, y vs PID+FF |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    // A change in percent, or a factor once it is tenfold or more (+233569701 % reads badly).
    let pct = |ours: f64, base: f64| {
        let r = ours / base;
        if r >= 10.0 { format!("{} x", sig(r)) } else { format!("{:+.0} %", 100.0 * (r - 1.0)) }
    };
    let ppid = paper_row(paper, 1, "PID").zip(paper_row(paper, 2, "PID"));
    for &hyper in hypers {
        for c in order.iter().filter(|c| c.hyper == hyper && c.activation == "tanh" && c.depth == 6) {
            let agg = &cells[c];
            let Some(m) = agg.metrics else {
                s += &format!("| {}, {} | {} |||||||\n", agg.model, hyper.name(), agg.status());
                continue;
            };
            let v: Vec<String> = (0..6).map(|a| pct(m[0][a].mean, pid[0][a].mean)).collect();
            let vs_ff = ff.map_or("-".into(), |f| {
                format!("{} x", sig((m[0][0].mean + m[0][1].mean) / (f[0][0].mean + f[0][1].mean)))
            });
            s += &format!("| {}, {} | {} | {vs_ff} |\n", agg.model, hyper.name(), v.join(" | "));
        }
    }
    if let Some((p1, p2)) = ppid {
        for opt in RunOptimizer::ALL {
            let name = format!("PINN ({})", opt.label());
            if let Some((q1, q2)) = paper_row(paper, 1, &name).zip(paper_row(paper, 2, &name)) {
                let v: Vec<String> = (0..3)
                    .map(|a| pct(q1.mae[a], p1.mae[a]))
                    .chain((0..3).map(|a| pct(q2.mae[a], p2.mae[a])))
                    .collect();
                s += &format!("| *paper: {name}* | {} | |\n", v.join(" | "));
            }
        }
    }
    s.push('\n');
    s
}

fn sweeps_md(sweeps: &BTreeMap<String, SweepRecord>) -> String {
    if sweeps.is_empty() {
        return String::new();
    }
    let mut s = String::from(
        "## Stability sweeps (tuned cells)\n\nEach rate trained from the first seed's initialisation for the \
         sweep's epochs; stable = completed with a lower last loss than the first.\n\n| sweep | epochs | largest stable lr | rates (stable: +) |\n| --- | --- | --- | --- |\n",
    );
    for (id, r) in sweeps {
        let pts: Vec<String> =
            r.points.iter().map(|p| format!("{:.0e}{}", p.lr, if p.stable { "+" } else { "" })).collect();
        let best = r.largest_stable.map_or("none".into(), |l| format!("{l:.2e}"));
        s += &format!("| {id} | {} | {best} | {} |\n", r.epochs, pts.join(" "));
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plateau_is_counted_like_a_divergence_and_kept_out_of_the_means() {
        use crate::bench::{Outcome, RunRow};
        use crate::grid::{Cell, Hyper, RunRecord, Unit};
        use flight::Metrics;
        let cell = Cell {
            activation: "sigmoid".into(),
            depth: 6,
            optimizer: flight::config::RunOptimizer::Sgd,
            hyper: Hyper::Paper,
        };
        let record = |seed: u64, outcome: Outcome, error: f64| {
            let mut row =
                RunRow::unflown("PINN (SGD)".into(), outcome, format!("{outcome:?}"), Some(0.1), 1.0);
            row.metrics = Some(Metrics::from_errors(&[[error; 6]; 4], 0.005));
            RunRecord { id: format!("s{seed}"), unit: Unit::Pinn { cell: cell.clone(), seed }, row }
        };
        let mut runs =
            [record(0, Outcome::Ok, 0.01), record(1, Outcome::Ok, 0.03), record(2, Outcome::Plateau, 2.0)];
        let refs: Vec<&RunRecord> = runs.iter().collect();
        let agg = Aggregate::of("PINN (SGD)".into(), Some(cell.clone()), 3, &refs);
        assert_eq!(agg.flown, 2, "the plateau flew but is not averaged");
        let mae_x = agg.metrics.unwrap()[0][0].mean;
        assert!((mae_x - 0.02).abs() < 1e-12, "{mae_x}");
        assert_eq!(agg.status(), "2 ok, 1 plateau");
        // Runs that backed off are averaged by their outcome and named with their first back-off.
        runs[0].row.backoffs = vec![(424, 0.03), (500, 0.01)];
        runs[2].row.backoffs = vec![(78, 0.03)];
        let refs: Vec<&RunRecord> = runs.iter().collect();
        let agg = Aggregate::of("PINN (SGD)".into(), Some(cell.clone()), 3, &refs);
        assert_eq!(agg.flown, 2);
        assert_eq!(agg.status(), "2 ok, 1 plateau (2 backed off, epochs 78-424)");
    }

    #[test]
    fn numbers_keep_four_significant_digits() {
        assert_eq!(sig(3.6897), "3.690");
        assert_eq!(sig(0.0036), "0.003600");
        assert_eq!(sig(123.456), "123.5");
        assert_eq!(sig(2.5e-7), "2.50e-7");
        let s = Stat::of(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((s.mean, s.sd), (2.0, 1.0));
        assert_eq!(Stat::of(&[5.0]).unwrap().sd, 0.0);
    }
}
