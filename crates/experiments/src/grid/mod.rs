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

mod config;
mod figures;
mod plan;
mod run;

pub mod paper;
pub mod report;

pub use config::{ABLATION_TOML, GridAxes, GridConfig, Hyper};
pub use plan::{Cell, Grid, MAX_UNITS, SweepKey, Unit};
pub use run::{
    AblateOptions, AblateSummary, GridEvent, RunRecord, SweepPointRecord, SweepRecord, SweepTiming, ablate,
    claim_vehicle, dir_vehicle, load,
};

use std::path::PathBuf;

use flight::RunError;

use crate::store::ReadError;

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

impl From<ReadError> for GridError {
    fn from(e: ReadError) -> Self {
        match e {
            ReadError::Io(e) => Self::Io(e),
            ReadError::Corrupt { file, message } => Self::Corrupt { file, message },
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::write_bytes;
    use quad_dynamics::Vehicle;
    use std::collections::BTreeSet;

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
