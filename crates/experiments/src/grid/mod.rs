//! The ablation grid of the paper's Tables 1-8 (`cargo xtask ablate`).
//!
//! A grid file (configs/ablation.toml) is an experiment config (`[trajectory]`, `[sim]`, `[run]`
//! as in configs/star.toml) plus a `[grid]` section of axes: activations x depths x optimizers x
//! hyperparameters {paper, tuned} x seeds, and the `[run]` section's baselines. The grid's units
//! of work are:
//! - one flight per baseline controller (no seed: a flight is deterministic);
//! - one PINN training and flight per cell and seed (seeds `run.seed`, `run.seed + 1`, ...);
//! - one stability sweep per (activation, depth, optimizer) of the tuned cells, Adam included,
//!   from the first seed's initialisation. The sweep is shared by the seeds of a cell; it is the
//!   only dependency between units.
//!
//! Results go to one directory: `grid.toml` (the resolved grid), `sweeps/KEY.json`,
//! `runs/ID.json` (a [`RunRecord`]) and, for the baselines and the first seed, the flown
//! trajectory as `trajectories/ID.csv` and the trained network as `weights/ID.txt`
//! (`pinn_core::weights`; `quadpinn fly --pinn-weights` flies it again). Every file is written
//! atomically ([`crate::store`]), the trajectory and weights before their record, so a grid
//! killed at any moment leaves only whole files; with `resume` the units whose record exists are
//! skipped. Units run in parallel on a pool of `jobs` threads, each unit on one thread, heaviest
//! first ([`Grid::work_order`]: each free thread takes the next unit of that list); a unit's
//! numbers do not depend on the others or on the order, so any `jobs` gives the same files apart
//! from their `timing` fields.
//!
//! Sharding: the units are dealt out heaviest first to the shard with the least work so far
//! ([`Grid::shard_units`]; the work of a unit is the parameter count of its network, every PINN of
//! a grid training the same epochs on the same points), so the shards' work differs by at most one
//! unit's. A shard computes the sweeps its own units need (the sweeps are deterministic, so two
//! shards that both need one write identical files).

pub mod paper;
pub mod report;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path as FsPath, PathBuf};

use pinn_core::{Activation, Schedule};
use quad_dynamics::{SimOptions, Vehicle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use flight::RunError;
use flight::conditions::ConditionsConfig;
use flight::config::{ExperimentConfig, Prepared, RunConfig, RunOptimizer, SimConfig, prepare};
use flight::pinn::PinnOptions;
use flight::training::{MAX_DEPTH, MAX_WIDTH, SweepSettings, Training, check_training_size, sweep};
use flight::trajectory::TrajectoryConfig;

use crate::bench::{Bench, RunRow, no_stable_rate};
use crate::replay::save_trajectory_csv;
use crate::store::{ReadError, json, json_files, read_json, slug, write_bytes};

/// configs/ablation.toml, compiled in: the paper's grid.
pub const ABLATION_TOML: &str = include_str!("../../../../configs/ablation.toml");

/// The two kinds of PINN cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hyper {
    /// The plain network of the paper (no named options, unit weights) at the paper's optimizer
    /// settings (`grid.paper_lr`, momentum 0.99, constant rate, the last epoch's weights).
    Paper,
    /// The named options of the spec; every optimizer at the largest stable rate of its sweep,
    /// constant, with up to `run.backoffs` back-offs; the lowest-loss weights.
    Tuned,
}

impl Hyper {
    /// `paper` or `tuned`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Tuned => "tuned",
        }
    }
}

/// The `[grid]` section: the axes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridAxes {
    /// Activations (`tanh`, `sigmoid`, `sin`, `softplus`).
    pub activations: Vec<String>,
    /// Numbers of hidden layers.
    pub depths: Vec<usize>,
    /// Neurons per hidden layer.
    pub width: usize,
    /// Optimizers.
    pub optimizers: Vec<RunOptimizer>,
    /// Hyperparameter kinds.
    pub hyper: Vec<Hyper>,
    /// Seeds per cell.
    pub seeds: usize,
    /// The paper's learning rate, for every optimizer of the paper cells.
    pub paper_lr: f64,
}

/// A grid file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GridConfig {
    /// The reference trajectory.
    pub trajectory: TrajectoryConfig,
    /// Simulation rates.
    pub sim: SimConfig,
    /// Baselines, the PINN cascade and the training settings shared by every cell
    /// (`run.hidden` and `run.optimizers` are the grid's axes instead).
    #[serde(default)]
    pub run: RunConfig,
    /// The axes.
    pub grid: GridAxes,
    /// The conditions every flight of the grid flies in (ideal when absent; the PINNs are trained
    /// on the nominal model whatever the conditions).
    #[serde(default, skip_serializing_if = "ConditionsConfig::is_default")]
    pub conditions: ConditionsConfig,
}

/// Keys of `[run]` that a grid file may not set: the axes replace them.
const AXIS_KEYS: [(&str, &str); 2] =
    [("hidden", "grid.depths and grid.width"), ("optimizers", "grid.optimizers")];

impl GridConfig {
    /// Parses a grid file.
    pub fn from_toml(text: &str) -> Result<Self, GridError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| GridError::Toml(e.to_string()))?;
        if let Some(run) = table.get("run").and_then(toml::Value::as_table) {
            for (key, instead) in AXIS_KEYS {
                if run.contains_key(key) {
                    return Err(GridError::invalid(
                        format!("run.{key}"),
                        "set".into(),
                        format!("absent in a grid file: {instead} set it per cell"),
                    ));
                }
            }
        }
        toml::from_str(text).map_err(|e| GridError::Toml(e.to_string()))
    }

    /// The paper's grid (configs/ablation.toml).
    pub fn paper() -> Self {
        Self::from_toml(ABLATION_TOML).expect("the bundled grid parses")
    }

    /// The resolved grid as TOML, as written to `grid.toml` (without the unused axis keys of
    /// `[run]`, so that it parses back with [`GridConfig::from_toml`]).
    pub fn to_toml(&self) -> String {
        let mut table = toml::Table::try_from(self).expect("a grid serializes");
        if let Some(run) = table.get_mut("run").and_then(toml::Value::as_table_mut) {
            for (key, _) in AXIS_KEYS {
                run.remove(key);
            }
        }
        toml::to_string(&table).expect("a table serializes")
    }

    fn experiment(&self) -> ExperimentConfig {
        ExperimentConfig {
            trajectory: self.trajectory.clone(),
            sim: self.sim,
            run: self.run.clone(),
            conditions: self.conditions.clone(),
        }
    }
}

/// What can stop a grid (a diverged run does not: it is a result).
#[derive(Debug, thiserror::Error)]
pub enum GridError {
    /// The grid file is not valid TOML or has an unknown key or a wrong type.
    #[error("{0}")]
    Toml(String),
    /// A value is out of range.
    #[error("`{field}` = {value} is invalid: expected {expected}")]
    Invalid {
        /// The field, as `section.key`.
        field: String,
        /// What was given.
        value: String,
        /// What is allowed.
        expected: String,
    },
    /// The `[run]` section, the controllers or the trajectory.
    #[error(transparent)]
    Run(#[from] RunError),
    /// The simulation options.
    #[error(transparent)]
    Dynamics(#[from] quad_dynamics::DynamicsError),
    /// The output directory holds another grid.
    #[error(
        "{dir} holds a different grid (its grid.toml differs from this one): use the same grid file, seeds and epochs, or another --out"
    )]
    DifferentGrid {
        /// The directory.
        dir: PathBuf,
    },
    /// The output directory holds the runs of another vehicle.
    #[error(
        "{dir} holds the runs of another vehicle (its vehicle.toml, or the paper's vehicle when it has none, differs from this one): use the same --vehicle or another --out"
    )]
    DifferentVehicle {
        /// The directory.
        dir: PathBuf,
    },
    /// Results exist and `resume` was not asked for.
    #[error(
        "{dir} already holds {count} finished runs of this shard: pass --resume to keep them and run the rest, or choose another --out"
    )]
    WouldOverwrite {
        /// The directory.
        dir: PathBuf,
        /// Finished runs found.
        count: usize,
    },
    /// A result file cannot be read.
    #[error("{file}: {message} (delete the file to recompute it)")]
    Corrupt {
        /// The file.
        file: PathBuf,
        /// Why.
        message: String,
    },
    /// Reading or writing files.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A figure of the report could not be drawn.
    #[error(transparent)]
    Figure(#[from] crate::figures::FigureError),
}

impl GridError {
    fn invalid(field: String, value: String, expected: String) -> Self {
        Self::Invalid { field, value, expected }
    }
}

/// `i/n`: the `i`-th of `n` shards, 1-based.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1..=count.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Shard {
    /// The whole grid.
    pub const ALL: Shard = Shard { index: 1, count: 1 };
}

impl std::str::FromStr for Shard {
    type Err = GridError;

    fn from_str(s: &str) -> Result<Self, GridError> {
        let bad = || GridError::invalid("--shard".into(), format!("`{s}`"), "i/n with 1 <= i <= n".into());
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// One PINN cell of the grid.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Cell {
    /// Activation name.
    pub activation: String,
    /// Hidden layers.
    pub depth: usize,
    /// Optimizer.
    pub optimizer: RunOptimizer,
    /// Hyperparameter kind.
    pub hyper: Hyper,
}

/// The stability sweep a tuned cell needs: (activation, depth, optimizer).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct SweepKey {
    /// Activation name.
    pub activation: String,
    /// Hidden layers.
    pub depth: usize,
    /// Optimizer.
    pub optimizer: RunOptimizer,
}

impl SweepKey {
    /// The file stem in `sweeps/`.
    pub fn id(&self) -> String {
        format!("{}-d{}-{}", self.activation, self.depth, self.optimizer.name())
    }
}

/// A unit of work whose result is a row of the tables.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unit {
    /// A baseline controller file's flight.
    Baseline(String),
    /// A PINN cell with one seed.
    Pinn {
        /// The cell.
        cell: Cell,
        /// The seed.
        seed: u64,
    },
}

impl Unit {
    /// The file stem in `runs/` and `trajectories/`.
    pub fn id(&self) -> String {
        match self {
            Unit::Baseline(name) => format!("baseline-{}", slug(name)),
            Unit::Pinn { cell, seed } => format!(
                "{}-d{}-{}-{}-s{seed}",
                cell.activation,
                cell.depth,
                cell.optimizer.name(),
                cell.hyper.name()
            ),
        }
    }

    /// The sweep this unit needs, if any.
    pub fn sweep_key(&self) -> Option<SweepKey> {
        match self {
            Unit::Pinn { cell, .. } if cell.hyper == Hyper::Tuned => Some(SweepKey {
                activation: cell.activation.clone(),
                depth: cell.depth,
                optimizer: cell.optimizer,
            }),
            _ => None,
        }
    }
}

/// The result file of a unit (`runs/ID.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RunRecord {
    /// [`Unit::id`].
    pub id: String,
    /// The unit.
    pub unit: Unit,
    /// Its row; `row.timing` is the only part that differs between two runs of a grid.
    pub row: RunRow,
}

/// One learning rate of a recorded sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPointRecord {
    /// Learning rate.
    pub lr: f64,
    /// Stable: completed with a lower last loss than the first.
    pub stable: bool,
    /// How the short run ended.
    pub stop: String,
    /// First and last finite losses (absent when none was finite).
    pub losses: Option<(f64, f64)>,
}

/// The result file of a sweep (`sweeps/KEY.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepRecord {
    /// What was swept.
    pub key: SweepKey,
    /// The initialisation's seed.
    pub seed: u64,
    /// Epochs per short run.
    pub epochs: usize,
    /// Every rate tried.
    pub points: Vec<SweepPointRecord>,
    /// The largest stable rate.
    pub largest_stable: Option<f64>,
    /// Wall time, s.
    pub timing: SweepTiming,
}

/// Wall time of a sweep.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SweepTiming {
    /// s.
    pub wall_s: f64,
}

impl From<ReadError> for GridError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io(e) => Self::Io(e),
            ReadError::Corrupt { file, message } => Self::Corrupt { file, message },
        }
    }
}

/// A validated grid, ready to run.
#[derive(Debug, Clone)]
pub struct Grid {
    cfg: GridConfig,
    vehicle: Vehicle,
    prepared: Prepared,
    sim: SimOptions,
    activations: Vec<Activation>,
}

fn no_duplicates<T: PartialEq + std::fmt::Debug>(field: &str, v: &[T]) -> Result<(), GridError> {
    if v.is_empty() {
        return Err(GridError::invalid(format!("grid.{field}"), "[]".into(), "at least one value".into()));
    }
    for (i, a) in v.iter().enumerate() {
        if v[..i].contains(a) {
            return Err(GridError::invalid(
                format!("grid.{field}"),
                format!("{v:?}"),
                format!("each value once ({a:?} is repeated)"),
            ));
        }
    }
    Ok(())
}

/// The most units (runs) of one grid.
pub const MAX_UNITS: usize = 100_000;

impl Grid {
    /// Checks every field and resolves the controllers before any work starts. `read(name)` gives
    /// the text of a controller that is not bundled (a path).
    pub fn new(
        cfg: GridConfig,
        vehicle: Vehicle,
        read: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Self, GridError> {
        let g = &cfg.grid;
        let mut activations = Vec::new();
        for name in &g.activations {
            activations.push(Activation::from_name(name).ok_or_else(|| {
                GridError::invalid(
                    "grid.activations".into(),
                    format!("`{name}`"),
                    format!("one of {}", Activation::ALL.map(Activation::name).join(", ")),
                )
            })?);
        }
        no_duplicates("activations", &g.activations)?;
        no_duplicates("depths", &g.depths)?;
        no_duplicates("optimizers", &g.optimizers)?;
        no_duplicates("hyper", &g.hyper)?;
        if g.depths.contains(&0) {
            return Err(GridError::invalid(
                "grid.depths".into(),
                format!("{:?}", g.depths),
                "hidden layers >= 1".into(),
            ));
        }
        let positive = |field: &str, v: usize| {
            if v == 0 {
                Err(GridError::invalid(format!("grid.{field}"), "0".into(), "at least 1".into()))
            } else {
                Ok(())
            }
        };
        positive("width", g.width)?;
        positive("seeds", g.seeds)?;
        // The tables compare the optimizers alone.
        if cfg.run.lbfgs_iters > 0 {
            return Err(GridError::invalid(
                "run.lbfgs_iters".into(),
                cfg.run.lbfgs_iters.to_string(),
                "0 in a grid: its tables compare the optimizers alone (an L-BFGS stage is for `quadpinn run`)".into(),
            ));
        }
        // Each cell's training within the machine's means, and the grid within a count of units
        // that a directory of records and one report can hold.
        if g.width > MAX_WIDTH || g.depths.iter().any(|&d| d > MAX_DEPTH) {
            return Err(GridError::invalid(
                "grid.width and grid.depths".into(),
                format!("width {} x depths {:?}", g.width, g.depths),
                format!("1 to {MAX_DEPTH} layers, each of 1 to {MAX_WIDTH} neurons"),
            ));
        }
        for &depth in &g.depths {
            check_training_size(cfg.run.epochs, cfg.run.points, &vec![g.width; depth])?;
        }
        let units = cfg.run.controllers.len() as f64
            + (g.activations.len() * g.depths.len() * g.hyper.len() * g.optimizers.len()) as f64
                * g.seeds as f64;
        if units > MAX_UNITS as f64 {
            return Err(GridError::invalid(
                "grid.seeds".into(),
                g.seeds.to_string(),
                format!("a grid of at most {MAX_UNITS} units: these axes give {units:e}"),
            ));
        }
        if !(g.paper_lr.is_finite() && g.paper_lr > 0.0) {
            return Err(GridError::invalid(
                "grid.paper_lr".into(),
                g.paper_lr.to_string(),
                "a finite learning rate > 0".into(),
            ));
        }
        let prepared = prepare(&cfg.experiment(), &vehicle, read)?; // validates [sim] too
        let sim = cfg.sim.options();
        Ok(Self { cfg, vehicle, prepared, sim, activations })
    }

    /// The config.
    pub fn config(&self) -> &GridConfig {
        &self.cfg
    }

    /// The seeds of every cell.
    pub fn seeds(&self) -> impl Iterator<Item = u64> + '_ {
        (0..self.cfg.grid.seeds as u64).map(|k| self.cfg.run.seed + k)
    }

    /// Every unit: the baselines, then per activation, depth, hyperparameter kind and optimizer,
    /// the seeds.
    pub fn units(&self) -> Vec<Unit> {
        let g = &self.cfg.grid;
        let mut units: Vec<Unit> = self.cfg.run.controllers.iter().cloned().map(Unit::Baseline).collect();
        for activation in &g.activations {
            for &depth in &g.depths {
                for &hyper in &g.hyper {
                    for &optimizer in &g.optimizers {
                        let cell = Cell { activation: activation.clone(), depth, optimizer, hyper };
                        units.extend(self.seeds().map(|seed| Unit::Pinn { cell: cell.clone(), seed }));
                    }
                }
            }
        }
        units
    }

    /// The work of a unit, in network parameters (every PINN of a grid trains the same epochs on
    /// the same points; a tuned cell's sweep is computed before the runs); 0 for a baseline flight.
    pub fn cost(&self, unit: &Unit) -> f64 {
        match unit {
            Unit::Baseline(_) => 0.0,
            Unit::Pinn { cell, .. } => flight::training::parameter_bound(&vec![self.cfg.grid.width; cell.depth]),
        }
    }

    /// Every unit, heaviest first (ties in [`Grid::units`] order): the order in which the pool
    /// starts them and the shards are dealt.
    pub fn work_order(&self) -> Vec<Unit> {
        self.weighted_order().into_iter().map(|(_, u)| u).collect()
    }

    /// [`Grid::work_order`] with each unit's [`Grid::cost`], computed once.
    fn weighted_order(&self) -> Vec<(f64, Unit)> {
        let mut units: Vec<(f64, Unit)> = self.units().into_iter().map(|u| (self.cost(&u), u)).collect();
        units.sort_by(|a, b| b.0.total_cmp(&a.0)); // stable: ties keep the listing order
        units
    }

    /// The units of `shard`, heaviest first: the work order dealt out unit by unit to the shard
    /// with the least work so far (ties: the lowest index).
    pub fn shard_units(&self, shard: Shard) -> Vec<Unit> {
        let mut load = vec![0.0f64; shard.count];
        let mut mine = Vec::new();
        for (cost, unit) in self.weighted_order() {
            let k =
                (0..shard.count).min_by(|&a, &b| load[a].total_cmp(&load[b])).expect("at least one shard");
            load[k] += cost;
            if k + 1 == shard.index {
                mine.push(unit);
            }
        }
        mine
    }

    fn bench(&self) -> Bench<'_> {
        Bench {
            vehicle: &self.vehicle,
            path: &self.prepared.path,
            sim: &self.sim,
            pinn_cascade: &self.prepared.pinn_cascade,
            conditions: &self.prepared.conditions,
        }
    }

    /// The PINN options of a cell's network.
    pub fn options(&self, activation: &str, depth: usize, hyper: Hyper) -> PinnOptions {
        let i = self.cfg.grid.activations.iter().position(|a| a == activation).expect("an axis value");
        let base = match hyper {
            Hyper::Paper => PinnOptions::paper(),
            Hyper::Tuned => PinnOptions::tuned(),
        };
        PinnOptions {
            hidden: vec![self.cfg.grid.width; depth],
            activation: self.activations[i],
            points: self.cfg.run.points,
            ..base
        }
    }

    /// Runs a sweep.
    pub fn sweep(&self, key: &SweepKey) -> Result<SweepRecord, GridError> {
        let t0 = std::time::Instant::now();
        let r = &self.cfg.run;
        let opts = self.options(&key.activation, key.depth, Hyper::Tuned);
        let (v, path) = (&self.vehicle, &self.prepared.path);
        let s = sweep(v, path, &opts, key.optimizer, r.frac_order, r.seed, &SweepSettings::of(r))?;
        let points = s
            .points
            .iter()
            .map(|p| SweepPointRecord {
                lr: p.lr,
                stable: p.stable(),
                stop: p.stop.to_string(),
                losses: (p.losses.0.is_finite() && p.losses.1.is_finite()).then_some(p.losses),
            })
            .collect();
        Ok(SweepRecord {
            key: key.clone(),
            seed: r.seed,
            epochs: s.epochs,
            points,
            largest_stable: s.largest_stable,
            timing: SweepTiming { wall_s: t0.elapsed().as_secs_f64() },
        })
    }

    /// Runs one unit; a tuned cell takes its rate from `sweeps`.
    pub fn run_unit(
        &self,
        unit: &Unit,
        sweeps: &BTreeMap<SweepKey, SweepRecord>,
    ) -> Result<RunRow, GridError> {
        let r = &self.cfg.run;
        let (cell, seed) = match unit {
            Unit::Baseline(name) => {
                let controller =
                    &self.prepared.baselines.iter().find(|b| &b.0 == name).expect("a known baseline").1;
                return Ok(self.bench().baseline(name, controller)?);
            }
            Unit::Pinn { cell, seed } => (cell, *seed),
        };
        let opts = self.options(&cell.activation, cell.depth, cell.hyper);
        let kind = cell.optimizer;
        let training = match cell.hyper {
            Hyper::Paper => Training {
                optimizer: kind,
                lr: self.cfg.grid.paper_lr,
                frac_order: r.frac_order,
                schedule: Schedule::Constant,
                keep_best: false,
                epochs: r.epochs,
                seed,
                backoff: None,
                lbfgs: None,
            },
            Hyper::Tuned => {
                let key = unit.sweep_key().expect("a tuned cell has a sweep");
                let Some(lr) = sweeps.get(&key).expect("the sweeps run first").largest_stable else {
                    return Ok(no_stable_rate(kind, r, 0.0));
                };
                // Every optimizer alike: constant at its swept rate (Adam too: on the tanh 6 x 128
                // cell its decaying schedule was not better, docs/reproduction.md).
                Training { schedule: Schedule::Constant, ..Training::tuned(kind, lr, r, seed) }
            }
        };
        Ok(self.bench().pinn(&opts, &training, &mut |_, _| {})?)
    }
}

/// How to run a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct AblateOptions {
    /// Threads (runs in parallel).
    pub jobs: usize,
    /// The part of the grid to run.
    pub shard: Shard,
    /// Keep finished runs and run the rest.
    pub resume: bool,
    /// The results directory.
    pub out: PathBuf,
}

/// What a grid reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum GridEvent {
    /// Work is about to start: `sweeps` sweeps and `runs` runs to compute, `skipped` finished
    /// runs kept.
    Start {
        /// Sweeps to compute.
        sweeps: usize,
        /// Runs to compute.
        runs: usize,
        /// Finished runs kept.
        skipped: usize,
    },
    /// A sweep or run finished.
    Done {
        /// Its id.
        id: String,
        /// One line: the outcome.
        summary: String,
    },
}

/// What a grid did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AblateSummary {
    /// Ids of the runs computed, sorted.
    pub computed: Vec<String>,
    /// Ids of the sweeps computed, sorted.
    pub sweeps: Vec<String>,
    /// Finished runs that were kept.
    pub skipped: usize,
}

/// Runs `opts.shard` of the grid into `opts.out`; see the module docs.
pub fn ablate(
    grid: &Grid,
    opts: &AblateOptions,
    progress: &(dyn Fn(GridEvent) + Sync),
) -> Result<AblateSummary, GridError> {
    let out = &opts.out;
    let (runs_dir, sweeps_dir) = (out.join("runs"), out.join("sweeps"));
    let (traj_dir, weights_dir) = (out.join("trajectories"), out.join("weights"));
    let text = grid.cfg.to_toml();
    let grid_file = out.join("grid.toml");
    match std::fs::read_to_string(&grid_file) {
        Ok(old) if old != text => return Err(GridError::DifferentGrid { dir: out.clone() }),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => write_bytes(&grid_file, text.as_bytes())?,
        Err(e) => return Err(e.into()),
    }
    let units = grid.shard_units(opts.shard);
    let mut todo = Vec::new();
    let mut skipped = 0;
    for unit in units {
        let file = runs_dir.join(format!("{}.json", unit.id()));
        if file.exists() {
            let rec: RunRecord = read_json(&file)?;
            if rec.unit != unit {
                return Err(GridError::Corrupt {
                    file,
                    message: format!("holds {:?}, not {:?}", rec.unit, unit),
                });
            }
            skipped += 1;
        } else {
            todo.push(unit);
        }
    }
    if skipped > 0 && !opts.resume {
        return Err(GridError::WouldOverwrite { dir: out.clone(), count: skipped });
    }
    let keys: BTreeSet<SweepKey> = todo.iter().filter_map(Unit::sweep_key).collect();
    let (mut have, mut need) = (BTreeMap::new(), Vec::new());
    for key in keys {
        let file = sweeps_dir.join(format!("{}.json", key.id()));
        if file.exists() {
            let rec: SweepRecord = read_json(&file)?;
            have.insert(key, rec);
        } else {
            need.push(key);
        }
    }
    progress(GridEvent::Start { sweeps: need.len(), runs: todo.len(), skipped });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    let first_seed = grid.cfg.run.seed;
    pool.install(|| {
        let computed: Vec<SweepRecord> = need
            .par_iter()
            .map(|key| {
                let rec = grid.sweep(key)?;
                write_bytes(&sweeps_dir.join(format!("{}.json", key.id())), &json(&rec))?;
                let lr = rec
                    .largest_stable
                    .map_or("no stable rate".into(), |lr| format!("largest stable lr {lr:e}"));
                progress(GridEvent::Done { id: format!("sweep {}", key.id()), summary: lr });
                Ok(rec)
            })
            .collect::<Result<_, GridError>>()?;
        let sweep_ids = computed.iter().map(|r| r.key.id()).collect();
        have.extend(computed.into_iter().map(|r| (r.key.clone(), r)));
        // Each free thread takes the next unit of the work order (heaviest first), so the longest
        // units start at once and the short ones fill the end.
        let run_one = |unit: &Unit| -> Result<String, GridError> {
            let id = unit.id();
            let row = grid.run_unit(unit, &have)?;
            let keep_trajectory = !matches!(unit, Unit::Pinn { seed, .. } if *seed != first_seed);
            if keep_trajectory {
                if let Some(rec) = &row.record {
                    save_trajectory_csv(&traj_dir.join(format!("{id}.csv")), rec)?;
                }
                if let Some(w) = &row.weights {
                    write_bytes(&weights_dir.join(format!("{id}.txt")), w.as_bytes())?;
                }
            }
            let summary = format!("{}: {}", row.model, row.status);
            let rec = RunRecord { id: id.clone(), unit: unit.clone(), row };
            write_bytes(&runs_dir.join(format!("{id}.json")), &json(&rec))?;
            progress(GridEvent::Done { id: id.clone(), summary });
            Ok(id)
        };
        // par_bridge hands the units out in order to whichever thread is free: heaviest first.
        let mut ids = todo.iter().par_bridge().map(run_one).collect::<Result<Vec<String>, GridError>>()?;
        ids.sort();
        Ok(AblateSummary { computed: ids, sweeps: sweep_ids, skipped })
    })
}

/// The vehicle file a results directory's runs were flown with: its `vehicle.toml`, or the
/// paper's vehicle when it has none (directories of the paper's vehicle hold no file, as before
/// a grid could fly another).
pub fn dir_vehicle(dir: &FsPath) -> Result<String, GridError> {
    match std::fs::read_to_string(dir.join("vehicle.toml")) {
        Ok(text) => Ok(text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Ok(quad_dynamics::params::PAPER_VEHICLE_TOML.to_string())
        }
        Err(e) => Err(e.into()),
    }
}

/// Makes `dir` the results directory of a grid flown with the vehicle file `text`: refuses a
/// directory that holds runs of another vehicle, and writes `vehicle.toml` unless the vehicle is
/// the paper's.
pub fn claim_vehicle(dir: &FsPath, text: &str) -> Result<(), GridError> {
    let used = dir.join("grid.toml").exists() || dir.join("vehicle.toml").exists();
    if used && dir_vehicle(dir)? != text {
        return Err(GridError::DifferentVehicle { dir: dir.to_path_buf() });
    }
    if text != quad_dynamics::params::PAPER_VEHICLE_TOML && !dir.join("vehicle.toml").exists() {
        write_bytes(&dir.join("vehicle.toml"), text.as_bytes())?;
    }
    Ok(())
}

/// Reads every run record and sweep of a results directory (files of other kinds, such as
/// temporaries of a killed grid, are ignored).
pub fn load(dir: &FsPath) -> Result<(GridConfig, Vec<RunRecord>, Vec<SweepRecord>), GridError> {
    let grid_file = dir.join("grid.toml");
    let text = std::fs::read_to_string(&grid_file)
        .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", grid_file.display())))?;
    let cfg = GridConfig::from_toml(&text)
        .map_err(|e| GridError::Corrupt { file: grid_file.clone(), message: e.to_string() })?;
    let jsons = |sub: &str| json_files(&dir.join(sub));
    let runs = jsons("runs")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    let sweeps = jsons("sweeps")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    Ok((cfg, runs, sweeps))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_results_directory_holds_the_runs_of_one_vehicle() {
        let dir = std::env::temp_dir().join(format!("quadpinn-grid-vehicle-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let paper = quad_dynamics::params::PAPER_VEHICLE_TOML;
        let other = paper.replace("mass_kg = 1.2", "mass_kg = 1.3");
        // The paper's vehicle leaves no file (directories from before --vehicle stay valid).
        claim_vehicle(&dir, paper).unwrap();
        assert!(!dir.join("vehicle.toml").exists());
        // Once the directory holds a grid, it is the paper's vehicle's.
        write_bytes(&dir.join("grid.toml"), b"x").unwrap();
        assert!(matches!(claim_vehicle(&dir, &other), Err(GridError::DifferentVehicle { .. })));
        claim_vehicle(&dir, paper).unwrap();
        // Another vehicle in a fresh directory is recorded, and then only it is accepted.
        let dir2 = dir.join("other");
        claim_vehicle(&dir2, &other).unwrap();
        assert_eq!(dir_vehicle(&dir2).unwrap(), other);
        claim_vehicle(&dir2, &other).unwrap();
        let err = claim_vehicle(&dir2, paper).unwrap_err().to_string();
        assert!(err.contains("another vehicle"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_grid_takes_conditions_and_an_ideal_one_writes_none() {
        assert!(!GridConfig::paper().to_toml().contains("conditions"), "the ideal grid.toml is unchanged");
        let text = format!("{ABLATION_TOML}\n[conditions]\nname = \"lab\"\nestimator = \"ekf\"\n");
        let cfg = GridConfig::from_toml(&text).unwrap();
        assert_eq!(GridConfig::from_toml(&cfg.to_toml()).unwrap(), cfg, "round trip");
        let grid = Grid::new(cfg, Vehicle::paper(), &|_| None).unwrap();
        assert_eq!(grid.bench().conditions.config.label(), "lab");
        let bad = format!("{ABLATION_TOML}\n[conditions]\nmismatch = {{ mass_factor = 0.1 }}\n");
        let err = Grid::new(GridConfig::from_toml(&bad).unwrap(), Vehicle::paper(), &|_| None).unwrap_err();
        assert!(err.to_string().contains("conditions.mismatch.mass_factor"), "{err}");
    }

    #[test]
    fn shards_partition_the_units_and_bad_specs_name_the_range() {
        let s: Shard = "2/3".parse().unwrap();
        assert_eq!(s, Shard { index: 2, count: 3 });
        // Every unit in exactly one shard, heaviest first within each, and the shards' work within
        // one unit's of each other (against the previous round-robin dealing by listing order).
        let grid = Grid::new(GridConfig::paper(), Vehicle::paper(), &|_| None).unwrap();
        let all: BTreeSet<String> = grid.units().iter().map(Unit::id).collect();
        for n in [1, 3, 7, 12] {
            let shards: Vec<Vec<Unit>> =
                (1..=n).map(|k| grid.shard_units(Shard { index: k, count: n })).collect();
            let ids: Vec<String> = shards.iter().flatten().map(Unit::id).collect();
            assert_eq!(ids.len(), all.len());
            assert_eq!(ids.iter().cloned().collect::<BTreeSet<_>>(), all, "{n} shards");
            let work: Vec<f64> = shards.iter().map(|u| u.iter().map(|u| grid.cost(u)).sum()).collect();
            let heaviest = grid.units().iter().map(|u| grid.cost(u)).fold(0.0, f64::max);
            let (lo, hi) = work.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &w| (a.min(w), b.max(w)));
            assert!(hi - lo <= heaviest, "{n} shards: {work:?}");
            for s in &shards {
                assert!(s.windows(2).all(|w| grid.cost(&w[0]) >= grid.cost(&w[1])), "heaviest first");
            }
            let round_robin = (0..n)
                .map(|k| {
                    grid.units()
                        .iter()
                        .enumerate()
                        .filter(|(i, _)| i % n == k)
                        .map(|(_, u)| grid.cost(u))
                        .sum::<f64>()
                })
                .fold(0.0, f64::max);
            eprintln!(
                "{n} shards: longest shard {hi:e} parameter-runs (round robin by listing order: {round_robin:e}), shortest {lo:e}"
            );
            assert!(hi <= round_robin);
        }
        for bad in ["3/2", "0/2", "1", "a/b", "1/0", "-1/2"] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains("--shard") && e.contains("1 <= i <= n"), "{bad}: {e}");
        }
    }

    #[test]
    fn the_paper_grid_has_the_paper_cells() {
        let grid = Grid::new(GridConfig::paper(), Vehicle::paper(), &|_| None).unwrap();
        let units = grid.units();
        let g = &grid.config().grid;
        assert_eq!((g.activations.len(), g.depths.len(), g.optimizers.len(), g.hyper.len()), (2, 3, 5, 2));
        assert_eq!(
            units.len(),
            5 + 2 * 3 * 5 * 2 * g.seeds,
            "five baselines (PID, FOPID, PID+FF, SE(3), LQR)"
        );
        let ids: BTreeSet<String> = units.iter().map(Unit::id).collect();
        assert_eq!(ids.len(), units.len(), "ids are unique");
        assert!(ids.contains("tanh-d6-glfgd-paper-s0") && ids.contains("baseline-pid-tuned"));
        assert!(ids.contains("baseline-se3-tuned") && ids.contains("baseline-lqr-tuned"));
        // Sweeps: 2 activations x 3 depths x the 5 optimizers.
        let sweeps: BTreeSet<SweepKey> = units.iter().filter_map(Unit::sweep_key).collect();
        assert_eq!(sweeps.len(), 30);
        // The resolved grid parses back to itself.
        assert_eq!(&GridConfig::from_toml(&grid.config().to_toml()).unwrap(), grid.config());
    }

    #[test]
    fn bad_grid_files_name_the_field_and_the_allowed_values() {
        let with = |from: &str, to: &str| {
            let text = ABLATION_TOML.replacen(from, to, 1);
            assert_ne!(text, ABLATION_TOML, "{from} is in the bundled grid");
            GridConfig::from_toml(&text)
                .and_then(|c| Grid::new(c, Vehicle::paper(), &|_| None))
                .unwrap_err()
                .to_string()
        };
        let cases = [
            ("activations = [\"tanh\"", "activations = [\"relu\"", "grid.activations"),
            ("depths = [6, 5, 4]", "depths = [6, 0]", "grid.depths"),
            ("depths = [6, 5, 4]", "depths = [6, 6]", "repeated"),
            ("\"glfgd\"]", "\"lbfgs\"]", "unknown variant `lbfgs`"),
            ("seeds = 3", "seeds = 0", "grid.seeds"),
            ("paper_lr = 1e-3", "paper_lr = -1e-3", "grid.paper_lr"),
            ("epochs = 10000", "epochs = 0", "run.epochs"),
            ("frac_order = 1.5", "frac_order = 2.0", "(0, 2)"),
            ("[grid]", "[grid]\nwidht = 3", "unknown field `widht`"),
            ("[run]", "[run]\nhidden = [8]", "run.hidden"),
            ("leg_s = 3.64", "leg_s = 0.0", "leg_s"),
        ];
        for (from, to, want) in cases {
            let e = with(from, to);
            assert!(e.contains(want), "{to}: {e}");
        }
    }
}
