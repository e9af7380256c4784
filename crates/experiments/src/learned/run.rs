//! Running the loop: the training logs, the models fitted to them, the held-out flights (resumable,
//! one record per flight); reading a study directory back.

use std::path::{Path as FsPath, PathBuf};
use std::sync::Arc;

use control_pid::AnyController;
use control_pid::mpc::{Model, Mpc};
use flightlog::Channels;
use nalgebra::UnitQuaternion;
use quad_dynamics::state::{block, idx};
use quad_dynamics::{DynamicsError, Quadcopter, Vehicle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sysid::{
    AccelPlant, CommandMap, FitOptions, Hybrid, Identified, SignalOptions, Signals, VehicleOptions, identify,
    to_vehicle, train_hybrid,
};

use flight::{Crash, CrashReason, Flight, Metrics, fly_in};

use crate::robust::FlightOutcome;
use crate::store::{Kept, StudyError, json, json_files, read_json, read_kept, slug, write_bytes};

/// What the study's kept records are, in its would-overwrite error.
const WHAT: &str = "finished flights or logs";

use super::{
    LOG_VBAT_V, LearnedConfig, LearnedError, LearnedStudy, LoopController, LoopUnit, MpcModel, invalid,
};

/// How to run a study.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedOptions {
    /// Threads (flights in parallel).
    pub jobs: usize,
    /// Keep the logs and finished flights of the directory and run the rest.
    pub resume: bool,
    /// The results directory.
    pub out: PathBuf,
}

/// What a study reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum LearnedEvent {
    /// The training flights start.
    Logs {
        /// To fly.
        todo: usize,
        /// Kept.
        kept: usize,
    },
    /// The models are fitted: their summary.
    Fitted(Box<FitSummary>),
    /// The held-out flights start.
    Flights {
        /// To fly.
        todo: usize,
        /// Kept.
        skipped: usize,
    },
    /// A held-out flight finished.
    Flown,
    /// A kept record did not parse: set aside as `file`, its unit flown again.
    SetAside {
        /// Where the record is now.
        file: PathBuf,
        /// The parser's message.
        message: String,
    },
}

/// What the identification and the learning found (`models/fit.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSummary {
    /// Usable rows of the training logs.
    pub rows: usize,
    /// The identified parameters with their 95 % intervals, as printed.
    pub parameters: Vec<String>,
    /// The identified motor lag's time constant, s, and order (1: of the thrust; 2: critically
    /// damped, of the command).
    pub motor_tau_s: f64,
    /// See `motor_tau_s`.
    pub motor_order: usize,
    /// The identified vehicle's largest thrust over its weight.
    pub thrust_to_weight: f64,
    /// Rows the hybrid fitted, and its validation rows.
    pub hybrid_rows: (usize, usize),
    /// Epochs run and the epoch kept.
    pub hybrid_epochs: (usize, usize),
    /// One-step RMSE on the validation flights, linear (m/s^2) and angular (rad/s^2): the
    /// identified physics alone, then the hybrid.
    pub validation_physics: (f64, f64),
    /// As `validation_physics`, the hybrid.
    pub validation_hybrid: (f64, f64),
}

/// The models fitted to the logs.
#[derive(Debug, Clone)]
pub struct Models {
    /// The identified vehicle.
    pub vehicle: Vehicle,
    /// Its vehicle file (the text written to `models/identified.toml`).
    pub vehicle_toml: String,
    /// The identified physics.
    pub identified: Identified,
    /// The learned hybrid.
    pub hybrid: Hybrid,
    /// What was found.
    pub summary: FitSummary,
}

/// The record of one held-out flight (`flights/ID.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopRecord {
    /// The unit's id.
    pub id: String,
    /// The trajectory's name.
    pub trajectory: String,
    /// The condition's name.
    pub condition: String,
    /// The controller.
    pub controller: LoopController,
    /// The flight seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: FlightOutcome,
    /// The crash, if any.
    pub crash: Option<Crash>,
    /// The metrics (absent when the state stopped being finite).
    pub metrics: Option<Metrics>,
}

fn log_file(out: &FsPath, name: &str) -> PathBuf {
    out.join("logs").join(format!("{}.csv", slug(name)))
}

/// A flight as a plain log: the true state, the commands through `map` (see the module docs).
fn log_of(flight: &Flight, map: &CommandMap) -> Channels {
    let s = &flight.record.samples;
    Channels {
        t_s: s.iter().map(|x| x.t).collect(),
        position_m: s.iter().map(|x| block(&x.state, idx::POS)).collect(),
        velocity_m_s: s.iter().map(|x| block(&x.state, idx::VEL)).collect(),
        attitude: s
            .iter()
            .map(|x| {
                let e = block(&x.state, idx::EULER);
                UnitQuaternion::from_euler_angles(e.x, e.y, e.z)
            })
            .collect(),
        body_rate_rad_s: s.iter().map(|x| block(&x.state, idx::OMEGA)).collect(),
        rotor_cmd: s.iter().map(|x| std::array::from_fn(|j| map.pwm(x.command[(j + 1) % 4]))).collect(),
        vbat_v: vec![map.vbat_v; s.len()],
        ..Channels::default()
    }
}

fn crash_reason(r: CrashReason) -> &'static str {
    match r {
        CrashReason::Ground => "ground contact",
        CrashReason::Tilt => "tilt beyond the limit",
        CrashReason::Error => "position error beyond the limit",
        CrashReason::NonFinite => "non-finite state",
    }
}

/// Flies the training trajectories that have no log yet and writes their logs.
fn fly_logs(
    study: &LearnedStudy,
    opts: &LearnedOptions,
    progress: &(dyn Fn(LearnedEvent) + Sync),
) -> Result<usize, LearnedError> {
    let todo: Vec<_> = study.train_paths.iter().filter(|p| !log_file(&opts.out, &p.name).exists()).collect();
    let kept = study.train_paths.len() - todo.len();
    if kept > 0 && !opts.resume {
        return Err(StudyError::WouldOverwrite { dir: opts.out.clone(), count: kept, what: WHAT }.into());
    }
    progress(LearnedEvent::Logs { todo: todo.len(), kept });
    let seed = study.config.train.seed;
    todo.par_iter()
        .map(|p| {
            let crashed = |t_s, reason: CrashReason| LearnedError::TrainingCrashed {
                name: p.name.clone(),
                t_s,
                reason: crash_reason(reason).into(),
            };
            let f = match fly_in(
                &study.train_controller,
                &study.nominal,
                &p.path,
                &study.sim,
                &study.train_conditions,
                seed,
            ) {
                Ok(f) => f,
                Err(DynamicsError::NonFinite { t_s, .. }) => {
                    return Err(crashed(t_s, CrashReason::NonFinite));
                }
                Err(e) => return Err(e.into()),
            };
            if let Some(c) = f.crash {
                return Err(crashed(c.t_s, c.reason));
            }
            let mut csv = Vec::new();
            flightlog::write_plain(&log_of(&f, &study.command_map()), &mut csv)?;
            write_bytes(&log_file(&opts.out, &p.name), &csv)?;
            Ok(())
        })
        .collect::<Result<Vec<()>, LearnedError>>()?;
    Ok(todo.len())
}

/// Reads the study's logs from `out/logs` and fits the identified vehicle, the identified
/// physics and the learned hybrid (see the module docs).
///
/// # Errors
/// A log that cannot be read, or an identification or training that fails.
pub fn fit_models(study: &LearnedStudy, out: &FsPath) -> Result<Models, LearnedError> {
    let sopts = SignalOptions::simulated();
    let signals = study
        .train_paths
        .iter()
        .map(|p| {
            let file = log_file(out, &p.name);
            let f = std::fs::File::open(&file)
                .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", file.display())))?;
            Ok(Signals::read(&p.name, std::io::BufReader::new(f), &sopts)?)
        })
        .collect::<Result<Vec<_>, LearnedError>>()?;
    let raw = &study.nominal_raw;
    let map = study.command_map();
    let fopts = FitOptions::simulated(raw);
    let id = identify(&signals, &fopts)?;
    let vopts = VehicleOptions {
        vbat_v: Some(map.vbat_v),
        name: Some(format!("{}-identified", study.nominal.name)),
        speed_full_rad_s: Some(map.speed_full_rad_s),
    };
    let fit = to_vehicle(&id, &signals, raw, &vopts)?;
    let vehicle = Vehicle::try_from(fit.vehicle.clone())?;
    let mut vehicle_toml = format!(
        "# Identified by `quadpinn learned-mpc` from {} simulated logs of the true vehicle (guess: {}).\n",
        signals.len(),
        study.nominal.name
    );
    for s in &fit.sources {
        vehicle_toml.push_str(&format!("#   {} ({}): {}\n", s.field, s.source.label(), s.note));
    }
    vehicle_toml
        .push_str(&toml::to_string(&fit.vehicle).map_err(|e| invalid("identified vehicle", e, "TOML"))?);
    let (hybrid, rep) = train_hybrid(&id.model, &signals, &study.config.learn.hybrid())?;
    let summary = FitSummary {
        rows: id.rows,
        parameters: id
            .thrust_params
            .iter()
            .chain(&id.drag_params)
            .chain(&id.rotational_params)
            .chain(&id.derived)
            .map(|p| p.to_string())
            .collect(),
        motor_tau_s: id.model.motor_tau_s,
        motor_order: id.model.motor_order,
        thrust_to_weight: fit.thrust_to_weight,
        hybrid_rows: (rep.fit_rows, rep.validation_rows),
        hybrid_epochs: (rep.epochs, rep.best_epoch),
        validation_physics: (rep.validation_physics.lin_m_s2, rep.validation_physics.ang_rad_s2),
        validation_hybrid: (rep.validation_hybrid.lin_m_s2, rep.validation_hybrid.ang_rad_s2),
    };
    Ok(Models { vehicle, vehicle_toml, identified: id.model, hybrid, summary })
}

impl LearnedStudy {
    /// How the logs write a rotor speed command: PWM of the nominal speed limit at [`LOG_VBAT_V`].
    pub fn command_map(&self) -> CommandMap {
        CommandMap { speed_full_rad_s: self.nominal.speed_max, pwm_full: 65535.0, vbat_v: LOG_VBAT_V }
    }

    /// The held-out controllers built: the files for the nominal vehicle, each MPC file with each
    /// model (designed for the identified vehicle unless the model is the nominal one).
    pub fn build_controllers(
        &self,
        m: &Models,
    ) -> Result<Vec<(LoopController, AnyController)>, LearnedError> {
        let dt = 1.0 / self.sim.tick_hz;
        let mut out: Vec<_> =
            self.files.iter().map(|(n, c)| (LoopController::File(n.clone()), c.clone())).collect();
        for (file, raw) in &self.mpc {
            for &model in &self.config.test.models {
                let (design, plant): (&Vehicle, Model) = match model {
                    MpcModel::Nominal => (&self.nominal, Arc::new(Quadcopter::new(self.nominal.clone()))),
                    MpcModel::IdentifiedVehicle => (&m.vehicle, Arc::new(Quadcopter::new(m.vehicle.clone()))),
                    MpcModel::Identified => (
                        &m.vehicle,
                        Arc::new(AccelPlant::new(
                            m.identified.clone(),
                            m.vehicle.clone(),
                            self.command_map(),
                        )),
                    ),
                    MpcModel::Learned => (
                        &m.vehicle,
                        Arc::new(AccelPlant::new(m.hybrid.clone(), m.vehicle.clone(), self.command_map())),
                    ),
                };
                let id = LoopController::Mpc { file: file.clone(), model };
                let mpc = Mpc::with_model(raw.clone(), design, plant, dt)
                    .map_err(|source| flight::RunError::Controller { name: id.name(), source })?;
                out.push((id, AnyController::Mpc(mpc)));
            }
        }
        Ok(out)
    }

    /// Flies one held-out unit with `controller`.
    pub fn fly_unit(&self, unit: &LoopUnit, controller: &AnyController) -> Result<LoopRecord, LearnedError> {
        let cond = &self.conditions[unit.condition];
        let path = &self.test_paths[unit.trajectory];
        let seed = self.config.test.base_seed + unit.seed_index as u64;
        let flight = fly_in(controller, &self.nominal, &path.path, &self.sim, &cond.conditions, seed);
        let rec = |outcome, crash, metrics| LoopRecord {
            id: self.id(unit),
            trajectory: path.name.clone(),
            condition: cond.name.clone(),
            controller: unit.controller.clone(),
            seed,
            outcome,
            crash,
            metrics,
        };
        Ok(match flight {
            Ok(f) => rec(FlightOutcome::of(&f), f.crash, Some(f.metrics)),
            Err(DynamicsError::NonFinite { t_s, .. }) => {
                rec(FlightOutcome::Crashed, Some(Crash { t_s, reason: CrashReason::NonFinite }), None)
            }
            Err(e) => return Err(e.into()),
        })
    }
}

/// The first two stages: flies the training trajectories that have no log in `opts.out` yet,
/// then fits the models to the logs and writes `models/identified.toml` and `models/fit.json`.
/// Runs on the caller's rayon pool.
///
/// # Errors
/// As [`run_study`].
pub fn logs_and_models(
    study: &LearnedStudy,
    opts: &LearnedOptions,
    progress: &(dyn Fn(LearnedEvent) + Sync),
) -> Result<Models, LearnedError> {
    let out = &opts.out;
    fly_logs(study, opts, progress)?;
    let models = fit_models(study, out)?;
    write_bytes(&out.join("models").join("identified.toml"), models.vehicle_toml.as_bytes())?;
    write_bytes(&out.join("models").join("fit.json"), &json(&models.summary))?;
    progress(LearnedEvent::Fitted(Box::new(models.summary.clone())));
    Ok(models)
}

/// Writes `text` to `file`, or checks that the file already holds it.
fn keep_same(file: &FsPath, text: &str, dir: &FsPath) -> Result<(), LearnedError> {
    match std::fs::read_to_string(file) {
        Ok(old) if old != text => Err(StudyError::DifferentStudy { dir: dir.to_path_buf() }.into()),
        Ok(_) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(write_bytes(file, text.as_bytes())?),
        Err(e) => Err(e.into()),
    }
}

/// Runs the study into `opts.out` (see the module docs); returns the models and the number of
/// held-out flights flown now.
pub fn run_study(
    study: &LearnedStudy,
    opts: &LearnedOptions,
    progress: &(dyn Fn(LearnedEvent) + Sync),
) -> Result<(Models, usize), LearnedError> {
    let out = &opts.out;
    keep_same(&out.join("study.toml"), &study.config.to_toml(), out)?;
    keep_same(
        &out.join("vehicle.toml"),
        &toml::to_string(&study.nominal_raw).map_err(|e| invalid("vehicle", e, "TOML"))?,
        out,
    )?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.jobs.max(1))
        .build()
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    pool.install(|| {
        let models = logs_and_models(study, opts, progress)?;
        let controllers = study.build_controllers(&models)?;

        let flights_dir = out.join("flights");
        let units = study.units();
        let mut todo = Vec::new();
        for unit in &units {
            let id = study.id(unit);
            let file = flights_dir.join(format!("{id}.json"));
            if !file.exists() {
                todo.push(unit);
                continue;
            }
            match read_kept::<LoopRecord>(&file, opts.resume)? {
                Kept::Record(r) if r.id == id && r.controller == unit.controller => {}
                Kept::Record(r) => {
                    return Err(StudyError::Corrupt {
                        file,
                        message: format!("holds {} / {:?}, not {id}", r.id, r.controller),
                    }
                    .into());
                }
                Kept::SetAside { file, message } => {
                    progress(LearnedEvent::SetAside { file, message });
                    todo.push(unit);
                }
            }
        }
        let skipped = units.len() - todo.len();
        if skipped > 0 && !opts.resume {
            return Err(StudyError::WouldOverwrite { dir: out.clone(), count: skipped, what: WHAT }.into());
        }
        progress(LearnedEvent::Flights { todo: todo.len(), skipped });
        let flown = todo
            .par_iter()
            .map(|unit| {
                let c =
                    &controllers.iter().find(|(id, _)| *id == unit.controller).expect("a built controller").1;
                let rec = study.fly_unit(unit, c)?;
                write_bytes(&flights_dir.join(format!("{}.json", rec.id)), &json(&rec))?;
                progress(LearnedEvent::Flown);
                Ok(())
            })
            .collect::<Result<Vec<()>, LearnedError>>()?
            .len();
        Ok((models, flown))
    })
}

/// Reads a study directory: the study and every flight record.
pub fn load(dir: &FsPath) -> Result<(LearnedConfig, Vec<LoopRecord>), LearnedError> {
    let file = dir.join("study.toml");
    let text = std::fs::read_to_string(&file)
        .map_err(|e| std::io::Error::new(e.kind(), format!("reading {}: {e}", file.display())))?;
    let cfg = LearnedConfig::from_toml(&text)?;
    let flights = json_files(&dir.join("flights"))?.iter().map(|f| read_json(f)).collect::<Result<_, _>>()?;
    Ok((cfg, flights))
}
