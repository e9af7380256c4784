//! Running a grid: one unit (a baseline's flight, a sweep, a PINN's training and flight) and the
//! whole of a shard on a pool, resumable, one record per unit; reading a results directory back.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path as FsPath, PathBuf};

use pinn_core::Schedule;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use flight::pinn::PinnOptions;
use flight::training::{SweepSettings, Training, sweep};

use super::{Grid, GridConfig, GridError, Hyper, Shard, SweepKey, Unit};
use crate::bench::{Bench, RunRow, no_stable_rate};
use crate::replay::save_trajectory_csv;
use crate::store::{Kept, json, json_files, read_json, read_kept, write_bytes};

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

impl Grid {
    pub(super) fn bench(&self) -> Bench<'_> {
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
    /// A kept record did not parse: set aside as `file`, its run or sweep computed again.
    SetAside {
        /// Where the record is now (`NAME.json.corrupt`).
        file: std::path::PathBuf,
        /// The parser's message.
        message: String,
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
            let rec: RunRecord = match read_kept(&file, opts.resume)? {
                Kept::Record(r) => r,
                Kept::SetAside { file, message } => {
                    progress(GridEvent::SetAside { file, message });
                    todo.push(unit);
                    continue;
                }
            };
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
        if !file.exists() {
            need.push(key);
            continue;
        }
        match read_kept::<SweepRecord>(&file, opts.resume)? {
            Kept::Record(rec) => {
                have.insert(key, rec);
            }
            Kept::SetAside { file, message } => {
                progress(GridEvent::SetAside { file, message });
                need.push(key);
            }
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
