//! Running a study: the PINNs trained once, then every flight on a pool, resumable, one record
//! per flight; reading a study directory back.

use std::path::{Path as FsPath, PathBuf};

use quad_dynamics::DynamicsError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use flight::config::RunOptimizer;
use flight::pinn::{PinnController, PinnOptions};
use flight::{Crash, CrashReason, fly_controller_in, fly_in};

use crate::bench::{Bench, RunRow};
use crate::store::{Kept, json, json_files, read_json, read_kept, write_bytes};

use super::{ControllerId, FlightOutcome, FlightRecord, FlightUnit, RobustConfig, Study, StudyError};

impl Study {
    fn bench(&self) -> Bench<'_> {
        Bench {
            vehicle: &self.vehicle,
            path: &self.prepared.path,
            sim: &self.sim,
            pinn_cascade: &self.prepared.pinn_cascade,
            conditions: &self.ideal,
        }
    }

    /// Trains the PINN of `kind` on the nominal vehicle in the ideal world: its row (with the
    /// weights when it trained).
    pub fn train_pinn(&self, kind: RunOptimizer) -> Result<RunRow, StudyError> {
        let r = &self.config.run;
        Ok(self.bench().tuned_pinn(&PinnOptions::of_run(r), kind, r, &mut |_| {})?)
    }

    /// The PINN controllers of a weights file `file` (read as `text`), one per cascade.
    pub fn pinn_controllers(
        &self,
        optimizer: RunOptimizer,
        text: &str,
        file: &FsPath,
    ) -> Result<Vec<(ControllerId, PinnController)>, StudyError> {
        let tick_hz = self.sim.tick_hz;
        let cascade = self.prepared.pinn_cascade.clone();
        let plan = PinnController::from_weights(text, &self.vehicle, &self.prepared.path, tick_hz, cascade)
            .map_err(|e| StudyError::Corrupt { file: file.to_path_buf(), message: e.to_string() })?
            .plan;
        Ok(self
            .pinn_cascades
            .iter()
            .map(|(name, cascade)| {
                let id = ControllerId::Pinn { optimizer, cascade: name.clone() };
                (id, PinnController { plan: plan.clone(), cascade: cascade.clone() })
            })
            .collect())
    }

    /// Flies one unit; `pinns` holds the PINN controllers whose network trained (`None` for a
    /// PINN that did not).
    pub fn fly_unit(
        &self,
        unit: &FlightUnit,
        pinns: &[(ControllerId, PinnController)],
    ) -> Result<Option<FlightRecord>, StudyError> {
        let cond = &self.conditions[unit.condition];
        let seed = self.config.study.base_seed + unit.seed_index as u64;
        let (v, p, o) = (&self.vehicle, &self.prepared.path, &self.sim);
        let flight = match &unit.controller {
            ControllerId::Baseline(name) => {
                let controller =
                    &self.prepared.baselines.iter().find(|(n, _)| n == name).expect("a baseline").1;
                fly_in(controller, v, p, o, &cond.conditions, seed)
            }
            ControllerId::Pinn { .. } => match pinns.iter().find(|(k, _)| *k == unit.controller) {
                Some((_, c)) => fly_controller_in(c, v, p, o, &cond.conditions, seed),
                None => return Ok(None),
            },
        };
        let id = self.id(unit);
        let rec = |outcome, crash, metrics, estimation| FlightRecord {
            id: id.clone(),
            condition: cond.name.clone(),
            controller: unit.controller.clone(),
            seed,
            outcome,
            crash,
            metrics,
            estimation,
        };
        Ok(Some(match flight {
            Ok(f) => rec(FlightOutcome::of(&f), f.crash, Some(f.metrics), f.estimation),
            Err(DynamicsError::NonFinite { t_s, .. }) => {
                rec(FlightOutcome::Crashed, Some(Crash { t_s, reason: CrashReason::NonFinite }), None, None)
            }
            Err(e) => return Err(e.into()),
        }))
    }
}

/// How to run a study.
#[derive(Debug, Clone, PartialEq)]
pub struct RobustOptions {
    /// Threads (flights in parallel).
    pub jobs: usize,
    /// Keep finished flights and run the rest.
    pub resume: bool,
    /// The results directory.
    pub out: PathBuf,
}

/// What a study reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum StudyEvent {
    /// The PINN trainings start (`train` of them; `loaded` kept from an earlier run).
    Training {
        /// To train.
        train: usize,
        /// Loaded.
        loaded: usize,
    },
    /// A PINN finished: its summary.
    Trained(String),
    /// The flights start.
    Flights {
        /// To fly.
        todo: usize,
        /// Kept.
        skipped: usize,
    },
    /// A flight finished.
    Flown,
    /// A kept record did not parse: set aside as `file`, its unit computed again.
    SetAside {
        /// Where the record is now (`NAME.json.corrupt`).
        file: PathBuf,
        /// The parser's message.
        message: String,
    },
}

/// The training record of a study's PINN (`pinns/OPT.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PinnRecord {
    /// The optimizer.
    pub optimizer: RunOptimizer,
    /// The row of its training and ideal flight (wall times included: the only part that
    /// differs between two runs).
    pub row: RunRow,
}

/// Runs the study into `opts.out` (see the module docs); returns the number of flights flown now.
pub fn run_study(
    study: &Study,
    opts: &RobustOptions,
    progress: &(dyn Fn(StudyEvent) + Sync),
) -> Result<usize, StudyError> {
    let out = &opts.out;
    let text = study.config.to_toml();
    let file = out.join("study.toml");
    match std::fs::read_to_string(&file) {
        Ok(old) if old != text => return Err(StudyError::DifferentStudy { dir: out.clone() }),
        Ok(_) => {}
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => write_bytes(&file, text.as_bytes())?,
        Err(e) => return Err(e.into()),
    }
    let flights_dir = out.join("flights");
    let units = study.units();
    let mut todo = Vec::new();
    for unit in units {
        let id = study.id(&unit);
        let file = flights_dir.join(format!("{id}.json"));
        if !file.exists() {
            todo.push(unit);
            continue;
        }
        // A kept record must be this unit's; one that does not parse is flown again.
        let rec: FlightRecord = match read_kept(&file, opts.resume)? {
            Kept::Record(r) => r,
            Kept::SetAside { file, message } => {
                progress(StudyEvent::SetAside { file, message });
                todo.push(unit);
                continue;
            }
        };
        let seed = study.config.study.base_seed + unit.seed_index as u64;
        let cond = &study.conditions[unit.condition].name;
        if rec.id != id || &rec.condition != cond || rec.controller != unit.controller || rec.seed != seed {
            return Err(StudyError::Corrupt {
                file,
                message: format!(
                    "holds {} / {:?} / seed {}, not {cond} / {:?} / seed {seed}",
                    rec.condition, rec.controller, rec.seed, unit.controller
                ),
            });
        }
    }
    let skipped = study.units().len() - todo.len();
    if skipped > 0 && !opts.resume {
        return Err(StudyError::WouldOverwrite {
            dir: out.clone(),
            count: skipped,
            what: "finished flights",
        });
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    pool.install(|| {
        let kinds = &study.config.run.optimizers;
        let mut need = Vec::new();
        for &k in kinds {
            let file = out.join("pinns").join(format!("{}.json", k.name()));
            if !file.exists() {
                need.push(k);
            } else if let Kept::SetAside { file, message } = read_kept::<PinnRecord>(&file, opts.resume)? {
                progress(StudyEvent::SetAside { file, message });
                need.push(k);
            }
        }
        progress(StudyEvent::Training { train: need.len(), loaded: kinds.len() - need.len() });
        progress(StudyEvent::Flights { todo: todo.len(), skipped });
        let fly = |units: &[&FlightUnit], pinns: &[(ControllerId, PinnController)]| {
            units
                .par_iter()
                .map(|unit| {
                    let rec = study.fly_unit(unit, pinns)?;
                    if let Some(rec) = &rec {
                        write_bytes(&flights_dir.join(format!("{}.json", rec.id)), &json(rec))?;
                    }
                    progress(StudyEvent::Flown);
                    Ok(usize::from(rec.is_some()))
                })
                .collect::<Result<Vec<usize>, StudyError>>()
                .map(|v| v.into_iter().sum::<usize>())
        };
        let (baselines, pinn_units): (Vec<&FlightUnit>, Vec<&FlightUnit>) =
            todo.iter().partition(|u| matches!(u.controller, ControllerId::Baseline(_)));
        // The PINNs train while the baselines fly (a training is one long task on one thread).
        let (trained, flown_baselines) = rayon::join(
            || {
                need.par_iter()
                    .map(|&kind| {
                        let row = study.train_pinn(kind)?;
                        if let Some(w) = &row.weights {
                            write_bytes(
                                &out.join("weights").join(format!("{}.txt", kind.name())),
                                w.as_bytes(),
                            )?;
                        }
                        progress(StudyEvent::Trained(format!("PINN ({}): {}", kind.label(), row.status)));
                        let rec = PinnRecord { optimizer: kind, row };
                        write_bytes(&out.join("pinns").join(format!("{}.json", kind.name())), &json(&rec))?;
                        Ok(())
                    })
                    .collect::<Result<Vec<()>, StudyError>>()
            },
            || fly(&baselines, &[]),
        );
        trained?;
        let mut pinns = Vec::new();
        for &kind in kinds {
            let rec: PinnRecord = read_json(&out.join("pinns").join(format!("{}.json", kind.name())))?;
            if rec.row.trained() {
                let wfile = out.join("weights").join(format!("{}.txt", kind.name()));
                let text = std::fs::read_to_string(&wfile).map_err(|e| {
                    std::io::Error::new(e.kind(), format!("reading {}: {e}", wfile.display()))
                })?;
                pinns.extend(study.pinn_controllers(kind, &text, &wfile)?);
            }
        }
        Ok(flown_baselines? + fly(&pinn_units, &pinns)?)
    })
}

/// Reads a study directory: the study, the PINN records and every flight record.
pub fn load(dir: &FsPath) -> Result<(RobustConfig, Vec<PinnRecord>, Vec<FlightRecord>), StudyError> {
    let file = dir.join("study.toml");
    let text = std::fs::read_to_string(&file)
        .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", file.display())))?;
    let cfg = RobustConfig::from_toml(&text)?;
    let jsons = |sub: &str| json_files(&dir.join(sub));
    let pinns = jsons("pinns")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    let flights = jsons("flights")?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    Ok((cfg, pinns, flights))
}
