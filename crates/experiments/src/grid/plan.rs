//! A validated grid: its cells and units of work, their cost, the work order and the shards.

use pinn_core::Activation;
use quad_dynamics::{SimOptions, Vehicle};
use serde::{Deserialize, Serialize};

use flight::config::{Prepared, RunOptimizer, prepare};
use flight::training::{MAX_DEPTH, MAX_WIDTH, check_training_size};

use super::{GridConfig, GridError, Hyper, Shard};
use crate::store::slug;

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

/// A validated grid, ready to run.
#[derive(Debug, Clone)]
pub struct Grid {
    pub(super) cfg: GridConfig,
    pub(super) vehicle: Vehicle,
    pub(super) prepared: Prepared,
    pub(super) sim: SimOptions,
    pub(super) activations: Vec<Activation>,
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
            Unit::Pinn { cell, .. } => {
                flight::training::parameter_bound(&vec![self.cfg.grid.width; cell.depth])
            }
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
}
